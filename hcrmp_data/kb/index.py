"""Exact FAISS search over L2-normalised vectors: inner product = cosine, ties broken by position.

Passages are stored sorted by id, so breaking ties by index position breaks them by id. Scores are
compared after rounding to 1e-6, so that last-bit float noise cannot reorder equal passages.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

TIE_DECIMALS = 6  # scores equal to 6 decimals count as a tie, resolved by id
_MARGIN = 16  # extra candidates fetched so that ties around rank k are seen


@dataclass(frozen=True)
class Ranked:
    """The top-k of one query: index positions and scores, best first."""

    positions: tuple[int, ...]
    scores: tuple[float, ...]


def pin_faiss_threads() -> None:
    """One OpenMP thread for FAISS: a fixed reduction order (and no oversubscription under tests)."""
    import faiss

    faiss.omp_set_num_threads(1)


def build_flat_index(vectors: np.ndarray) -> Any:
    """An exact inner-product index (``IndexFlatIP``) holding ``vectors`` in row order."""
    import faiss
    import numpy as np

    pin_faiss_threads()
    matrix = np.ascontiguousarray(vectors, dtype=np.float32)
    if matrix.ndim != 2 or matrix.shape[0] == 0:
        raise ValueError(f"expected a non-empty (n, dim) matrix, got shape {matrix.shape}")
    index = faiss.IndexFlatIP(int(matrix.shape[1]))
    index.add(matrix)
    return index


def search(index: Any, queries: np.ndarray, k: int) -> list[Ranked]:
    """Top-``k`` positions and scores per query row, ties broken by position (= by id)."""
    import numpy as np

    pin_faiss_threads()
    n = int(index.ntotal)
    k = min(k, n)
    if k <= 0 or len(queries) == 0:
        return [Ranked((), ()) for _ in range(len(queries))]
    matrix = np.ascontiguousarray(queries, dtype=np.float32)
    fetch = min(n, k + _MARGIN)
    scores, positions = index.search(matrix, fetch)
    out = []
    for row in range(len(matrix)):
        row_scores, row_pos = scores[row], positions[row]
        if fetch < n and _tie_reaches_end(row_scores, k):
            full_scores, full_pos = index.search(matrix[row : row + 1], n)
            row_scores, row_pos = full_scores[0], full_pos[0]
        out.append(_rank(row_scores, row_pos, k))
    return out


def _tie_reaches_end(scores: np.ndarray, k: int) -> bool:
    """True when the k-th score ties with the last fetched one, so unseen candidates might tie too."""
    return round(float(scores[k - 1]), TIE_DECIMALS) == round(float(scores[-1]), TIE_DECIMALS)


def _rank(scores: np.ndarray, positions: np.ndarray, k: int) -> Ranked:
    pairs = [
        (round(float(s), TIE_DECIMALS), int(p), float(s)) for s, p in zip(scores, positions, strict=True) if int(p) >= 0
    ]
    pairs.sort(key=lambda item: (-item[0], item[1]))
    top = pairs[:k]
    return Ranked(positions=tuple(p for _, p, _ in top), scores=tuple(s for _, _, s in top))
