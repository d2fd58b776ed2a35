"""The regulatory knowledge base behind HCRMP's Contextual Stability Anchor.

Corpus (``kb/passages/*.jsonl``) -> validated passages with critic-weight priors -> embeddings ->
an exact FAISS inner-product index in a KB artifact -> ``KnowledgeBase.search_batch`` for the hint
pipeline (a ``minilm`` KB ranks by cosine fused with BM25, ``hcrmp_data.kb.ranking``). Nothing heavy
is imported here: faiss, torch and sentence-transformers load on first use.
"""

from __future__ import annotations

from hcrmp_data.kb.build import BuildResult, KbBuildConfig, build_kb
from hcrmp_data.kb.corpus import Corpus, CorpusError, Passage, load_corpus
from hcrmp_data.kb.embedders import EMBEDDERS, Embedder, EmbedderError, EmbedderOptions, make_embedder
from hcrmp_data.kb.lexical import Bm25
from hcrmp_data.kb.priors import WeightPrior, combine_priors
from hcrmp_data.kb.ranking import DENSE, FUSED, RankingConfig, ranking_for
from hcrmp_data.kb.retrieval import Hit, KbError, KnowledgeBase, Retrieval, open_kb

__all__ = [
    "DENSE",
    "EMBEDDERS",
    "FUSED",
    "Bm25",
    "BuildResult",
    "Corpus",
    "CorpusError",
    "Embedder",
    "EmbedderError",
    "EmbedderOptions",
    "Hit",
    "KbBuildConfig",
    "KbError",
    "KnowledgeBase",
    "Passage",
    "RankingConfig",
    "Retrieval",
    "WeightPrior",
    "build_kb",
    "combine_priors",
    "load_corpus",
    "make_embedder",
    "open_kb",
    "ranking_for",
]
