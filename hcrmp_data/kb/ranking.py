"""How a KB ranks passages for a query: plain dense cosine, or the fused ``minilm`` ranking.

Fused ranking (what ``--embedder minilm`` means since KB impl 2; ``minilm-dense`` is the plain cosine):

1. dense: cosine of the MiniLM query vector with every passage vector (float64 from the float32 index);
2. lexical: BM25 over the same passage documents (``hcrmp_data.kb.lexical``), for the query with the
   glosses of its condition codes appended (``query_expansion``, ``hcrmp_data.kb.thesaurus``; the
   dense half embeds the query without them);
3. fusion: ``base = (1 - a) * z(dense) + a * z(lexical)``, each z-scored over the passages for that
   query (so the two scales meet; a query without any known term has z(lexical) = 0).

Two more stages exist, measured and left off by default (``FUSED``), because they helped the dev
split but cost the held-out test split (docs/kb.md has the numbers):

- rule clusters (``cluster_weight`` g > 0): two passages are neighbours when their passage vectors
  have cosine >= ``cluster_cosine`` or their tag sets have Jaccard >= ``cluster_tag_jaccard`` (both
  from the corpus alone, never from eval labels); the score becomes
  ``base + g * max(base over the passage and its neighbours)``, pulling restatements up together;
- text pooling (``text_weight`` w > 0): a passage's vector is the normalised
  ``v(document) + w * v(rule text)`` (``hcrmp_data.kb.build.embed_passages``).

Scores are rounded to ``TIE_DECIMALS`` and ties broken by position (= by id), as for dense search.
Everything is float64 NumPy in a fixed order, so the same KB and query give the same ranking.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

from hcrmp_data.kb.index import TIE_DECIMALS, Ranked
from hcrmp_data.kb.lexical import BM25_B, BM25_K1, BM25_REVISION, Bm25
from hcrmp_data.kb.thesaurus import GLOSSES_REVISION, gloss_query

if TYPE_CHECKING:
    import numpy as np

FUSED_EMBEDDERS = frozenset({"minilm"})  # embedders whose KBs rank with the fused pipeline by default


@dataclass(frozen=True)
class RankingConfig:
    """The ranking recorded in a KB's spec; plain cosine ranking when every weight is zero."""

    lexical_weight: float = 0.0  # a: weight of z(BM25) against z(cosine)
    cluster_weight: float = 0.0  # g: weight of the best score in the passage's rule cluster
    text_weight: float = 0.0  # w: passage vector = normalised v(document) + w * v(rule text)
    cluster_cosine: float = 0.7  # passage-passage cosine that makes two passages neighbours
    cluster_tag_jaccard: float = 0.25  # tag-set Jaccard that makes two passages neighbours
    bm25_k1: float = BM25_K1
    bm25_b: float = BM25_B
    query_expansion: str = ""  # "" or GLOSSES_REVISION: BM25 reads the query with its condition glosses

    def __post_init__(self) -> None:
        if self.query_expansion not in ("", GLOSSES_REVISION):
            raise ValueError(
                f"query_expansion={self.query_expansion!r}: this version knows only {GLOSSES_REVISION!r}; "
                "rebuild the KB with `hcrmp-data build-kb`"
            )
        if not 0.0 <= self.lexical_weight < 1.0:
            raise ValueError(f"lexical_weight={self.lexical_weight}: must lie in [0, 1)")
        if self.cluster_weight < 0.0 or self.text_weight < 0.0:
            raise ValueError(f"cluster_weight={self.cluster_weight}, text_weight={self.text_weight}: must be >= 0")

    @property
    def dense(self) -> bool:
        """True when scores are plain cosines (no BM25, no clusters): FAISS search ranks directly."""
        return self.lexical_weight == 0.0 and self.cluster_weight == 0.0

    def to_config(self) -> dict[str, Any]:
        if self.dense and self.text_weight == 0.0:
            return {"name": "dense"}
        return {"name": "fused", "lexical": BM25_REVISION, "normalise": "zscore", **asdict(self)}

    @classmethod
    def from_config(cls, config: dict[str, Any] | None) -> RankingConfig:
        """The inverse of ``to_config``; a KB without a ranking entry (impl 1) ranks dense, one without
        ``query_expansion`` (impl 2) runs BM25 on the plain query."""
        if not config or config.get("name") == "dense":
            return DENSE
        fields: dict[str, Any] = {k: float(config[k]) for k in asdict(DENSE) if k in config and k != "query_expansion"}
        return cls(**fields, query_expansion=str(config.get("query_expansion", "")))


DENSE = RankingConfig()
FUSED = RankingConfig(lexical_weight=0.3, query_expansion=GLOSSES_REVISION)  # chosen on dev only (docs/kb.md)


def ranking_for(embedder_name: str) -> RankingConfig:
    """The default ranking of KBs built with ``embedder_name``."""
    return FUSED if embedder_name in FUSED_EMBEDDERS else DENSE


def zscore(scores: np.ndarray) -> np.ndarray:
    """Row-wise (x - mean) / std; a constant row becomes zeros."""

    mean = scores.mean(axis=1, keepdims=True)
    std = scores.std(axis=1, keepdims=True)
    std[std == 0.0] = 1.0
    return (scores - mean) / std


def cluster_adjacency(vectors: np.ndarray, tags: Sequence[Sequence[str]], config: RankingConfig) -> np.ndarray:
    """Boolean ``(n, n)``: passage j is in passage i's rule cluster (always including i itself)."""
    import numpy as np

    matrix = np.asarray(vectors, dtype=np.float64)
    cosine = np.round(matrix @ matrix.T, TIE_DECIMALS)
    adjacency = cosine >= config.cluster_cosine
    sets = [frozenset(t) for t in tags]
    for i, a in enumerate(sets):
        for j in range(i + 1, len(sets)):
            union = len(a | sets[j])
            if union and len(a & sets[j]) / union >= config.cluster_tag_jaccard:
                adjacency[i, j] = adjacency[j, i] = True
    np.fill_diagonal(adjacency, True)
    return adjacency


class FusedRanker:
    """Dense + BM25 + rule-cluster ranking over one KB's passages (see the module docstring)."""

    def __init__(
        self, vectors: np.ndarray, documents: Sequence[str], tags: Sequence[Sequence[str]], config: RankingConfig
    ) -> None:
        import numpy as np

        if len(vectors) != len(documents) or len(documents) != len(tags):
            raise ValueError("vectors, documents and tags must have one row per passage")
        self.config = config
        self.vectors = np.ascontiguousarray(vectors, dtype=np.float64)
        self.bm25 = Bm25(documents, k1=config.bm25_k1, b=config.bm25_b)
        self.adjacency = cluster_adjacency(self.vectors, tags, config)
        self._neighbours = [np.flatnonzero(row) for row in self.adjacency]

    def scores(self, query_vectors: np.ndarray, query_texts: Sequence[str]) -> np.ndarray:
        """``(len(queries), n)`` float64 final scores."""
        import numpy as np

        dense = np.asarray(query_vectors, dtype=np.float64) @ self.vectors.T
        a, g = self.config.lexical_weight, self.config.cluster_weight
        if a > 0.0:
            base = (1.0 - a) * zscore(dense) + a * zscore(self.bm25.scores(self.lexical_queries(query_texts)))
        else:
            base = dense
        if g == 0.0:
            return base
        best = np.empty_like(base)
        for j, members in enumerate(self._neighbours):
            best[:, j] = base[:, members].max(axis=1)
        return base + g * best

    def lexical_queries(self, query_texts: Sequence[str]) -> list[str]:
        """The texts BM25 scores: the (normalised) queries, glossed when ``query_expansion`` is set."""
        if self.config.query_expansion:
            return [gloss_query(text) for text in query_texts]
        return list(query_texts)

    def rank(self, query_vectors: np.ndarray, query_texts: Sequence[str], k: int) -> list[Ranked]:
        """Top-``k`` positions and scores per query, ties (to ``TIE_DECIMALS``) broken by position."""
        import numpy as np

        scores = self.scores(query_vectors, query_texts)
        n = scores.shape[1]
        k = min(k, n)
        positions = np.arange(n)
        out = []
        for row in scores:
            order = np.lexsort((positions, -np.round(row, TIE_DECIMALS)))[:k]
            out.append(Ranked(positions=tuple(int(p) for p in order), scores=tuple(float(row[p]) for p in order)))
        return out
