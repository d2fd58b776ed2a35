"""The retrieval API the hint pipeline uses: condition descriptions in, top-k passages and priors out.

>>> kb = KnowledgeBase.open(None, home)                      # latest KB artifact under home
>>> [r.ids for r in kb.search_batch(["scenario=merging; density=high"], k=3)]

Opening an artifact checks it before trusting it: kind and format version, the index and passages
files against the manifest's hashes (a tampered or truncated file is an error, not a wrong answer),
the vector count and dimension against the config, and the embedder against the one asked for.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.errors import HcrmpError
from hcrmp_data.kb.build import (
    BUILD_COMMAND,
    FORMAT_VERSION,
    INDEX_FILE,
    KB_KIND,
    PASSAGES_TABLE,
    embed_passages,
    normalise_query,
    passage_document,
)
from hcrmp_data.kb.corpus import Corpus, Passage
from hcrmp_data.kb.embedders import Embedder, EmbedderOptions, make_embedder, options_from_config
from hcrmp_data.kb.priors import WeightPrior, combine_priors
from hcrmp_data.kb.ranking import RankingConfig, ranking_for
from hcrmp_data.names import COMPONENTS

if TYPE_CHECKING:
    from hcrmp_data.store import Artifact


class KbError(HcrmpError):
    """A KB artifact is missing, damaged, or does not fit the query (e.g. another embedder)."""


@dataclass(frozen=True)
class Hit:
    """One retrieved passage with its score and rank (1 = best).

    ``score`` is what the KB ranks by: the cosine similarity for a dense KB, the fused score
    (``hcrmp_data.kb.ranking``) for a ``minilm`` KB; ``cosine`` is always the plain cosine.
    """

    rank: int
    score: float
    passage: Passage
    cosine: float | None = None

    @property
    def id(self) -> str:
        return self.passage.id

    @property
    def prior(self) -> WeightPrior:
        return self.passage.prior

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``kb search --json`` prints a list of these."""
        p = self.passage
        return {
            "rank": self.rank,
            "id": p.id,
            "score": round(self.score, 6),
            "cosine": round(self.cosine, 6) if self.cosine is not None else None,
            "text": p.text,
            "situation": p.situation,
            "questions": list(p.questions),
            "source": p.source,
            "provision": p.provision,
            "jurisdiction": p.jurisdiction,
            "kind": p.kind,
            "tags": list(p.tags),
            "scenarios": list(p.scenarios),
            "prior": p.prior.to_json(),
        }


@dataclass(frozen=True)
class Retrieval:
    """The top-k passages for one query, best first."""

    query: str
    hits: tuple[Hit, ...]

    @property
    def ids(self) -> list[str]:
        return [h.id for h in self.hits]

    @property
    def scores(self) -> list[float]:
        return [h.score for h in self.hits]

    @property
    def priors(self) -> list[WeightPrior]:
        return [h.prior for h in self.hits]

    def combined_prior(self) -> WeightPrior:
        """The retrieved priors intersected in rank order (conflicting lower ranks are skipped)."""
        return combine_priors(self.priors)


class KnowledgeBase:
    """A searchable KB: the passages, their FAISS index and the embedder that made the vectors."""

    def __init__(
        self,
        passages: Sequence[Passage],
        index: Any,
        embedder: Embedder,
        artifact: Artifact | None = None,
        ranking: RankingConfig | None = None,
    ) -> None:
        if int(index.ntotal) != len(passages):
            raise KbError(f"index holds {index.ntotal} vectors for {len(passages)} passages")
        self.passages: tuple[Passage, ...] = tuple(passages)
        self.index = index
        self.embedder = embedder
        self.artifact = artifact
        self.ranking = ranking if ranking is not None else ranking_for(embedder.name)
        self._ranker: Any = None
        self._vectors: Any = None

    @property
    def vectors(self) -> Any:
        """The passage vectors (float32, row i = passage i), read back from the index once."""
        if self._vectors is None:
            self._vectors = self.index.reconstruct_n(0, int(self.index.ntotal))
        return self._vectors

    def _fused(self) -> Any:
        if self._ranker is None:
            from hcrmp_data.kb.ranking import FusedRanker

            self._ranker = FusedRanker(
                self.vectors,
                [passage_document(p) for p in self.passages],
                [p.tags for p in self.passages],
                self.ranking,
            )
        return self._ranker

    @property
    def id(self) -> str | None:
        """The KB artifact id (None for an in-memory KB built by ``from_corpus``)."""
        return self.artifact.id if self.artifact is not None else None

    @classmethod
    def from_corpus(cls, corpus: Corpus, embedder: Embedder) -> KnowledgeBase:
        """An in-memory KB over ``corpus`` (what ``kb eval`` uses; nothing is written)."""
        from hcrmp_data.kb.index import build_flat_index

        vectors = embed_passages(embedder, corpus.passages)
        return cls(corpus.passages, build_flat_index(vectors), embedder)

    @classmethod
    def open(
        cls,
        ref: str | os.PathLike[str] | Artifact | None,
        home: str | os.PathLike[str] | None = None,
        *,
        embedder: str | None = None,
        options: EmbedderOptions | None = None,
    ) -> KnowledgeBase:
        """Open a KB artifact by id, id prefix, path or Artifact; None means the latest under ``home``.

        ``embedder`` is the embedder the caller intends to query with; a KB built with another one is
        an error (its vectors live in another space). ``options`` reach the query-time embedder (e.g.
        a different ``openai_base_url`` for the same model).
        """
        artifact = _resolve(ref, home)
        if artifact.kind != KB_KIND:
            raise KbError(
                f"artifact {artifact.id} is a {artifact.kind!r} artifact, not a KB; "
                f"pass a kb-... id or build one with `{BUILD_COMMAND}`"
            )
        try:
            artifact.require_format(FORMAT_VERSION, regenerate=BUILD_COMMAND)
        except HcrmpError as exc:
            raise KbError(str(exc)) from exc
        config = artifact.config
        built = config.get("embedder") or {}
        built_name = str(built.get("name"))
        if embedder is not None and embedder != built_name:
            raise KbError(
                f"KB {artifact.id} was built with embedder {built_name!r}, but {embedder!r} was asked for; "
                f"its vectors only match {built_name!r} queries: search with --embedder {built_name}, or "
                f"build a matching KB with `{BUILD_COMMAND} --embedder {embedder}`"
            )
        _check_files(artifact)
        index = _read_index(artifact)
        if int(index.ntotal) != int(config["count"]) or int(index.d) != int(config["dim"]):
            raise KbError(
                f"{artifact.file(INDEX_FILE)}: index has {index.ntotal} vectors of dimension {index.d}, "
                f"the manifest says {config['count']} of dimension {config['dim']}; the artifact is "
                f"damaged: rebuild it with `{BUILD_COMMAND}`"
            )
        passages = _read_passages(artifact)
        if len(passages) != int(config["count"]):
            raise KbError(
                f"artifact {artifact.id}: {len(passages)} passages, the manifest says {config['count']}; "
                f"rebuild it with `{BUILD_COMMAND}`"
            )
        if options is None:
            options = options_from_config(built)
        query_embedder = make_embedder(built_name, options)
        if query_embedder.revision != built.get("revision"):
            raise KbError(
                f"KB {artifact.id} was built with {built_name} revision {built.get('revision')!r}, but the "
                f"installed embedder is {query_embedder.revision!r}; the vectors would not match: rebuild "
                f"with `{BUILD_COMMAND} --embedder {built_name}`"
            )
        try:
            ranking = RankingConfig.from_config(config.get("ranking"))
        except ValueError as exc:
            raise KbError(f"KB {artifact.id}: ranking {exc}") from exc
        return cls(passages, index, query_embedder, artifact, ranking)

    def search(self, query: str, k: int = 3) -> Retrieval:
        """The top-k passages for one condition description."""
        return self.search_batch([query], k)[0]

    def search_batch(self, queries: Sequence[str], k: int = 3) -> list[Retrieval]:
        """The top-k passages for each description; one embedding call and one FAISS search."""
        from hcrmp_data.kb.index import search

        if isinstance(queries, str):
            raise TypeError("search_batch takes a list of queries; use search() for one")
        if k < 1:
            raise KbError(f"-k {k}: ask for at least one passage")
        if not queries:
            return []
        texts = [normalise_query(q) for q in queries]
        vectors = self.embedder.embed(texts)
        if vectors.shape[1] != int(self.index.d):
            raise KbError(
                f"query vectors have dimension {vectors.shape[1]}, the index {self.index.d}: the embedder "
                "does not match the one the KB was built with"
            )
        if self.ranking.dense:
            ranked = search(self.index, vectors, k)
            cosines = [r.scores for r in ranked]
        else:
            import numpy as np

            ranked = self._fused().rank(vectors, texts, k)
            passage_vectors = self.vectors
            cosines = [
                tuple(float(np.dot(vectors[row], passage_vectors[p])) for p in r.positions)
                for row, r in enumerate(ranked)
            ]
        return [
            Retrieval(
                query=query,
                hits=tuple(
                    Hit(rank=i + 1, score=score, passage=self.passages[pos], cosine=cos)
                    for i, (pos, score, cos) in enumerate(zip(r.positions, r.scores, cosine, strict=True))
                ),
            )
            for query, r, cosine in zip(queries, ranked, cosines, strict=True)
        ]

    def rank_all(self, queries: Sequence[str]) -> list[list[str]]:
        """Every passage id ranked for each query (for MRR over the full ranking)."""
        return [r.ids for r in self.search_batch(queries, k=len(self.passages))]


def _resolve(ref: str | os.PathLike[str] | Artifact | None, home: str | os.PathLike[str] | None) -> Artifact:
    from hcrmp_data.store import Artifact, Store

    if isinstance(ref, Artifact):
        return ref
    store = Store(home)
    if ref is None:
        latest = store.latest(KB_KIND)
        if latest is None:
            raise KbError(
                f"no KB artifact under {store.root}; build one with `{BUILD_COMMAND}` "
                "(or pass --index ID|PATH, or the --home it was built in)"
            )
        return latest
    return store.open(ref)


def _check_files(artifact: Artifact) -> None:
    """Rehash the index and the passages table; a mismatch with the manifest is a clear error."""
    from hcrmp_data.store import file_hash, parquet_hash

    recorded = {entry["path"]: entry for entry in artifact.files}
    wanted = [INDEX_FILE, *[str(p.relative_to(artifact.path)) for p in artifact.table_paths(PASSAGES_TABLE)]]
    for rel in wanted:
        entry = recorded.get(rel)
        path = artifact.path / rel
        if entry is None or not path.is_file():
            raise KbError(
                f"{path}: missing from KB artifact {artifact.id}; the artifact is damaged: rebuild it with "
                f"`{BUILD_COMMAND}` (a rebuild writes a fresh copy)"
            )
        try:
            got = parquet_hash(path)[0] if rel.endswith(".parquet") else file_hash(path)
        except Exception as exc:  # pyarrow raises its own error types for a corrupt file
            raise KbError(f"{path}: unreadable ({type(exc).__name__}); rebuild it with `{BUILD_COMMAND}`") from exc
        if got != entry.get("hash"):
            raise KbError(
                f"{path}: content does not match the manifest of {artifact.id} (tampered or truncated); "
                f"run `hcrmp-data verify {artifact.id}` and rebuild it with `{BUILD_COMMAND}`"
            )


def _read_index(artifact: Artifact) -> Any:
    import faiss

    path = artifact.file(INDEX_FILE)
    try:
        return faiss.read_index(str(path))
    except RuntimeError as exc:
        raise KbError(f"{path}: FAISS cannot read the index ({exc}); rebuild it with `{BUILD_COMMAND}`") from exc


def _read_passages(artifact: Artifact) -> list[Passage]:
    table = artifact.table(PASSAGES_TABLE).sort_by([("position", "ascending")])
    rows = table.to_pylist()
    passages = []
    for expected, row in enumerate(rows):
        if row["position"] != expected:
            raise KbError(f"artifact {artifact.id}: passages table has a gap at position {expected}")
        prior = WeightPrior(
            lo=tuple(row[f"{a}_lo"] for a in COMPONENTS),  # type: ignore[arg-type]
            hi=tuple(row[f"{a}_hi"] for a in COMPONENTS),  # type: ignore[arg-type]
        )
        passages.append(
            Passage(
                id=row["id"],
                text=row["text"],
                source=row["source"],
                provision=row["provision"],
                jurisdiction=row["jurisdiction"],
                kind=row["kind"],
                tags=tuple(row["tags"]),
                scenarios=tuple(row["scenarios"]),
                prior=prior,
                situation=row["situation"],
                questions=tuple(row.get("questions") or ()),  # absent in KBs before impl 3
            )
        )
    return passages


def open_kb(ref: str | Path | None, home: str | Path | None = None, **kwargs: Any) -> KnowledgeBase:
    """Shorthand for ``KnowledgeBase.open``."""
    return KnowledgeBase.open(ref, home, **kwargs)
