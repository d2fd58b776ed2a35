"""Okapi BM25 over the passage documents, in NumPy: the lexical half of the ``minilm`` ranking.

MiniLM-L6 matches situations well but blurs specific words ("cyclist", "tailgating", "indicator");
BM25 keeps them. Tokens are those of the hash embedder (``hash_tokens``: lowercase, stop words
dropped, light stemming), the vocabulary is sorted, and every score is a float64 sum over the
query's distinct terms in vocabulary order, so the same documents and query give the same bytes.

    score(q, d) = sum_{t in set(q)} idf(t) * tf(t, d) * (k1 + 1) / (tf(t, d) + k1 * (1 - b + b * |d| / avgdl))
    idf(t) = ln(1 + (N - df(t) + 0.5) / (df(t) + 0.5))      (the non-negative "Lucene" form)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from hcrmp_data.kb.embedders import hash_tokens

if TYPE_CHECKING:
    import numpy as np

BM25_K1 = 1.2  # term-frequency saturation (the usual default)
BM25_B = 0.75  # document-length normalisation (the usual default)
BM25_REVISION = "bm25-v1-hash_tokens"  # bump when the tokeniser or the formula changes


class Bm25:
    """A BM25 index over ``documents`` (row i of every score matrix is document i)."""

    def __init__(self, documents: Sequence[str], k1: float = BM25_K1, b: float = BM25_B) -> None:
        import numpy as np

        if not documents:
            raise ValueError("BM25 needs at least one document")
        if k1 < 0 or not 0.0 <= b <= 1.0:
            raise ValueError(f"BM25 parameters k1={k1}, b={b}: need k1 >= 0 and 0 <= b <= 1")
        self.k1, self.b = float(k1), float(b)
        tokens = [hash_tokens(doc) for doc in documents]
        self.vocabulary: dict[str, int] = {t: i for i, t in enumerate(sorted({t for doc in tokens for t in doc}))}
        tf = np.zeros((len(documents), len(self.vocabulary)), dtype=np.float64)
        for row, doc in enumerate(tokens):
            for token in doc:
                tf[row, self.vocabulary[token]] += 1.0
        n = float(len(documents))
        df = (tf > 0).sum(axis=0).astype(np.float64)
        self.idf = np.log1p((n - df + 0.5) / (df + 0.5))
        length = tf.sum(axis=1)
        mean_length = float(length.mean()) or 1.0
        norm = self.k1 * (1.0 - self.b + self.b * length / mean_length)
        with np.errstate(invalid="ignore", divide="ignore"):
            weights = np.where(tf > 0, tf * (self.k1 + 1.0) / (tf + norm[:, None]), 0.0)
        # (vocabulary, documents), C order: one query term is one contiguous row
        self.weights = np.ascontiguousarray((weights * self.idf[None, :]).T)
        self.size = len(documents)

    def terms(self, query: str) -> list[int]:
        """Vocabulary ids of the query's distinct known terms, ascending (a fixed summation order)."""
        return sorted({self.vocabulary[t] for t in hash_tokens(query) if t in self.vocabulary})

    def scores(self, queries: Sequence[str]) -> np.ndarray:
        """``(len(queries), len(documents))`` float64 BM25 scores; a query with no known term scores 0."""
        import numpy as np

        out = np.zeros((len(queries), self.size), dtype=np.float64)
        for row, query in enumerate(queries):
            for term in self.terms(query):  # sequential adds: the same order for every batch
                out[row] += self.weights[term]
        return out
