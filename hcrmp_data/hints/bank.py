"""The SCM memory bank's nearest-neighbour index: exact while small, HNSW (single-threaded) when large.

Entries are the structured condition vectors (``conditions.condition_vector``), one per distinct
condition key; re-adding a key replaces its payload, not its vector. Below ``exact_below`` entries a
numpy scan gives the exact nearest (ties to the earliest entry). From then on a FAISS HNSW graph,
built and searched on one thread in insertion order (so the same run gives the same graph and
answers), proposes ``candidates`` neighbours that are re-ranked exactly by (distance, entry); the
benchmark reports its agreement with brute force next to the latencies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BankConfig:
    """Index settings (``SemanticCache`` passes them through)."""

    exact_below: int = 4096  # entries under which the numpy scan is used (exact)
    hnsw_m: int = 16  # HNSW graph degree
    ef_construction: int = 64  # HNSW build beam
    ef_search: int = 32  # HNSW search beam
    candidates: int = 8  # neighbours re-ranked exactly


class NearestBank:
    """Vectors keyed by an integer condition key; ``nearest(q)`` is the closest entry's position."""

    def __init__(self, dim: int, config: BankConfig | None = None) -> None:
        self.dim = dim
        self.config = config or BankConfig()
        self._vectors = np.zeros((1024, dim), dtype=np.float32)
        self._n = 0
        self._slot: dict[int, int] = {}
        self._hnsw = None

    def __len__(self) -> int:
        return self._n

    def position(self, key: int) -> int | None:
        """Entry position of a key, or None."""
        return self._slot.get(int(key))

    def add(self, key: int, vector: np.ndarray) -> int:
        """Insert (or find) the entry of ``key``; returns its position."""
        key = int(key)
        pos = self._slot.get(key)
        if pos is not None:
            return pos
        if self._n == len(self._vectors):
            self._vectors = np.concatenate([self._vectors, np.zeros_like(self._vectors)])
        pos = self._n
        self._vectors[pos] = vector
        self._n += 1
        self._slot[key] = pos
        if self._hnsw is not None:
            self._hnsw.add(self._vectors[pos : pos + 1])
        elif self._n >= self.config.exact_below:
            self._build_hnsw()
        return pos

    def add_many(self, keys: np.ndarray, vectors: np.ndarray) -> None:
        """Bulk insert (benchmarks): new keys in order, then one HNSW batch add when large.

        Deterministic, but FAISS inserts a batch by graph level, so the graph can differ from adding
        the same entries one by one; runs use ``add`` (what they received, in order).
        """
        fresh = []
        for key, vec in zip(keys, vectors, strict=True):
            key = int(key)
            if key in self._slot:
                continue
            while self._n + len(fresh) >= len(self._vectors):
                self._vectors = np.concatenate([self._vectors, np.zeros_like(self._vectors)])
            self._slot[key] = self._n + len(fresh)
            self._vectors[self._n + len(fresh)] = vec
            fresh.append(key)
        start = self._n
        self._n += len(fresh)
        if self._hnsw is not None:
            self._hnsw.add(self._vectors[start : self._n])
        elif self._n >= self.config.exact_below:
            self._build_hnsw()

    def _build_hnsw(self) -> None:
        import faiss

        faiss.omp_set_num_threads(1)
        index = faiss.IndexHNSWFlat(self.dim, self.config.hnsw_m)
        index.hnsw.efConstruction = self.config.ef_construction
        index.hnsw.efSearch = self.config.ef_search
        index.add(self._vectors[: self._n])
        self._hnsw = index

    def nearest(self, query: np.ndarray, exclude: int | None = None) -> tuple[int, float]:
        """(position, Euclidean distance) of the nearest entry other than ``exclude``; (-1, inf) if none."""
        if self._n - (exclude is not None) <= 0:
            return -1, float("inf")
        q = np.asarray(query, dtype=np.float32).reshape(1, self.dim)
        if self._hnsw is None:
            return self.brute_force(q[0], exclude)
        _, idx = self._hnsw.search(q, self.config.candidates + 1)
        cand = idx[0][(idx[0] >= 0) & (idx[0] != (-2 if exclude is None else exclude))]
        d2 = ((self._vectors[cand] - q) ** 2).sum(axis=1)
        order = np.lexsort((cand, d2))
        best = int(cand[order[0]])
        return best, float(np.sqrt(d2[order[0]]))

    def brute_force(self, query: np.ndarray, exclude: int | None = None) -> tuple[int, float]:
        """The exact nearest by a full numpy scan (ties: the earliest entry)."""
        if self._n - (exclude is not None) <= 0:
            return -1, float("inf")
        d2 = ((self._vectors[: self._n] - np.asarray(query, dtype=np.float32)) ** 2).sum(axis=1)
        if exclude is not None:
            d2[exclude] = np.inf
        best = int(np.argmin(d2))
        return best, float(np.sqrt(d2[best]))
