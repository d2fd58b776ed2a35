"""``build-kb``: embed the corpus and write a KB artifact (FAISS index + passages Parquet + manifest).

The artifact id is a content address of (corpus sha256, embedder name and revision, dimension, count,
index layout), so the same corpus and embedder always map to the same artifact and a rebuild with
anything changed writes a new one next to it; the artifact in use is never touched.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from hcrmp_data.kb.corpus import Corpus, Passage, load_corpus
from hcrmp_data.kb.embedders import (
    BATCH_SIZE,
    DEFAULT_OPENAI_BASE_URL,
    DEFAULT_OPENAI_MODEL,
    Embedder,
    EmbedderOptions,
    make_embedder,
)
from hcrmp_data.kb.ranking import ranking_for
from hcrmp_data.names import COMPONENTS

if TYPE_CHECKING:
    import numpy as np
    import pyarrow as pa

    from hcrmp_data.store import Artifact, ArtifactSpec

KB_KIND = "kb"
FORMAT_VERSION = 1  # layout: index.faiss + passages table + config keys below
IMPL_VERSION = 3  # bump when this module changes the vectors or rows it writes for the same config
# impl 2: the spec records the ranking (fused BM25 + rule clusters for minilm) and the query normaliser
# impl 3: passages carry doc2query questions (embedded, a `questions` column); BM25 reads glossed queries
INDEX_FILE = "index.faiss"
PASSAGES_TABLE = "passages"
INDEX_TYPE = "IndexFlatIP"
THREADS = 1  # torch and FAISS threads while embedding and indexing
DOCUMENT_TEMPLATE = "situation+text+tags+questions-v2"  # what is embedded per passage (see passage_document)
BUILD_COMMAND = "hcrmp-data build-kb"
QUERY_NORMALISER = "words+no-speed-figures-v2"  # what normalise_query does (recorded in the spec)
_SPEED_FIGURE = re.compile(r"\(?\b\d+(?:\.\d+)?\s?(?:km/h|kph|mph)\)?", re.IGNORECASE)


@dataclass(frozen=True)
class KbBuildConfig:
    """What ``build-kb`` builds (also the ``[kb]`` section of a pipeline file)."""

    corpus: str = "kb"  # corpus folder (with passages/*.jsonl), a folder of *.jsonl, or one file
    embedder: Literal["minilm", "hash", "openai", "hybrid", "minilm-dense"] = "minilm"  # makes the vectors
    hash_dim: int = 1024  # hash (and hybrid) embedder: number of buckets
    hybrid_alpha: float = 0.7  # hybrid embedder: weight of the minilm part
    openai_base_url: str = DEFAULT_OPENAI_BASE_URL  # openai embedder: server root up to /v1
    openai_model: str = DEFAULT_OPENAI_MODEL  # openai embedder: model name

    def embedder_options(self) -> EmbedderOptions:
        """The embedder-specific part of this config."""
        return EmbedderOptions(
            hash_dim=self.hash_dim,
            openai_base_url=self.openai_base_url,
            openai_model=self.openai_model,
            hybrid_alpha=self.hybrid_alpha,
        )


@dataclass(frozen=True)
class BuildResult:
    """What ``build_kb`` produced: the artifact, whether it is new, and the corpus it came from."""

    artifact: Artifact
    created: bool
    corpus: Corpus


def passage_document(passage: Passage) -> str:
    """The text embedded (and BM25-indexed) for a passage: situation, rule, topic tags, questions.

    Queries describe situations while rules read like law; the plain-language situation line, the
    curated tags ("return gap", "blind spot") and the questions the passage answers (doc2query,
    written from the passage) are document expansion that bridges the two registers.
    """
    topics = ", ".join(tag.replace("_", " ") for tag in passage.tags)
    lead = f"{passage.situation} " if passage.situation else ""
    tail = f" Questions: {' '.join(passage.questions)}" if passage.questions else ""
    return f"{lead}{passage.text} Topics: {topics}.{tail}"


def normalise_query(text: str) -> str:
    """Query text as embedded and matched: speed figures dropped, snake_case and key=value become words.

    "scenario=occluded_pedestrian; ego_speed_bin=3" -> "scenario occluded pedestrian; ego speed bin 3";
    "80 km/h limit; ego slow" -> "limit; ego slow". A speed figure says little about which rule applies,
    but it pulls a short query towards the few passages that quote speeds (e.g. expressway gaps at
    100 km/h); the hint pipeline still shows the figures to the LLM, only retrieval ignores them.
    """
    text = _SPEED_FIGURE.sub(" ", text)
    return " ".join(text.replace("_", " ").replace("=", " ").split())


def embed_passages(embedder: Embedder, passages: tuple[Passage, ...]) -> np.ndarray:
    """Vectors for the passages in their (id) order; what both the index and ``kb eval`` use.

    With a ranking whose ``text_weight`` w is positive (``minilm``), a passage's vector is the
    normalised ``v(document) + w * v(text)``: the rule text embedded on its own as well, pooled into
    one unit vector, so that the rule's own wording counts next to the situation-led document.
    """
    import numpy as np

    from hcrmp_data.kb.embedders import _normalise

    vectors = embedder.embed([passage_document(p) for p in passages])
    weight = ranking_for(embedder.name).text_weight
    if weight > 0.0 and len(passages):
        texts = embedder.embed([p.text for p in passages])
        vectors = _normalise(vectors + np.float32(weight) * texts)
    return vectors


def kb_spec(corpus: Corpus, embedder: Embedder, dim: int) -> ArtifactSpec:
    """The artifact spec; everything that changes the vectors or rows is in its config."""
    from hcrmp_data.store import ArtifactSpec

    config: dict[str, Any] = {
        "corpus_sha256": corpus.sha256,
        "count": len(corpus),
        "dim": int(dim),
        "embedder": embedder.config(),
        "index": {"type": INDEX_TYPE, "metric": "inner_product", "normalised": True},
        "document": DOCUMENT_TEMPLATE,
        "query": QUERY_NORMALISER,
        "ranking": ranking_for(embedder.name).to_config(),
        "batch_size": BATCH_SIZE,
        "threads": THREADS,
    }
    return ArtifactSpec(kind=KB_KIND, format_version=FORMAT_VERSION, impl_version=IMPL_VERSION, config=config)


def passages_table(passages: tuple[Passage, ...]) -> pa.Table:
    """The ``passages`` table (schema in ``hcrmp_data.kb.schemas``), one row per index vector."""
    import pyarrow as pa

    columns: dict[str, Any] = {
        "position": pa.array(range(len(passages)), type=pa.int32()),
        "id": pa.array([p.id for p in passages], type=pa.string()),
        "text": pa.array([p.text for p in passages], type=pa.string()),
        "situation": pa.array([p.situation for p in passages], type=pa.string()),
        "questions": pa.array([list(p.questions) for p in passages], type=pa.list_(pa.string())),
        "source": pa.array([p.source for p in passages], type=pa.string()),
        "provision": pa.array([p.provision for p in passages], type=pa.string()),
        "jurisdiction": pa.array([p.jurisdiction for p in passages], type=pa.string()),
        "kind": pa.array([p.kind for p in passages], type=pa.string()),
        "tags": pa.array([list(p.tags) for p in passages], type=pa.list_(pa.string())),
        "scenarios": pa.array([list(p.scenarios) for p in passages], type=pa.list_(pa.string())),
    }
    for i, name in enumerate(COMPONENTS):
        columns[f"{name}_lo"] = pa.array([p.prior.lo[i] for p in passages], type=pa.float64())
        columns[f"{name}_hi"] = pa.array([p.prior.hi[i] for p in passages], type=pa.float64())
    return pa.table(columns)


def build_kb(home: str | Path, config: KbBuildConfig | None = None, **overrides: Any) -> BuildResult:
    """Embed the corpus and write (or find) its KB artifact under ``home``.

    Keyword overrides replace config fields, e.g. ``build_kb(home, embedder="hash")``.
    """
    import faiss

    import hcrmp_data.kb.schemas  # noqa: F401  (registers the passages schema with the store)
    from hcrmp_data.kb.index import build_flat_index
    from hcrmp_data.seeding import pin_threads
    from hcrmp_data.store import Store

    pin_threads(THREADS)  # the store records (and verify checks) that builds ran on pinned threads
    config = dataclasses.replace(config or KbBuildConfig(), **overrides)
    corpus = load_corpus(config.corpus)
    embedder = make_embedder(config.embedder, config.embedder_options())
    store = Store(home)
    known_dim = getattr(embedder, "dim", None)
    vectors = None
    if known_dim is None:  # openai: the dimension is only known from the server's answer
        vectors = embed_passages(embedder, corpus.passages)
        known_dim = int(vectors.shape[1])
    spec = kb_spec(corpus, embedder, int(known_dim))

    def write(writer: Any) -> None:
        matrix = vectors if vectors is not None else embed_passages(embedder, corpus.passages)
        if matrix.shape != (len(corpus), spec.config["dim"]):
            raise AssertionError(f"embedder returned {matrix.shape}, expected ({len(corpus)}, dim)")
        index = build_flat_index(matrix)
        faiss.write_index(index, str(writer.path(INDEX_FILE)))
        writer.write_table(PASSAGES_TABLE, passages_table(corpus.passages))
        writer.set_summary(
            {
                "passages": len(corpus),
                "dim": int(matrix.shape[1]),
                "embedder": embedder.name,
                "embedder_revision": embedder.revision,
                "faiss_version": faiss.__version__,
                "corpus_files": list(corpus.files),
            }
        )

    artifact, created = store.build(spec, write)
    return BuildResult(artifact=artifact, created=created, corpus=corpus)
