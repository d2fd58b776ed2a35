"""The SCM memory bank's nearest-neighbour index: a coarse first level on the scenario, then exact or HNSW.

Entries are the structured condition vectors (``conditions.condition_vector``), one per distinct
condition key; re-adding a key keeps its vector (the cache replaces the hint it points to).

First level: one partition per scenario class (the key's leading field). The vector's scenario
one-hot is weighted so that any two conditions of different scenarios are farther apart
(>= 3 * sqrt(2) = 4.24) than any two of the same scenario (<= 3.57, every other field at its
extreme), so the nearest entry lies in the query's own partition whenever that partition has one;
only an empty partition sends the search to the others. Within a partition: below ``exact_below``
entries a numpy scan gives the exact nearest (ties to the earliest entry); from then on a FAISS HNSW
graph, built and searched on one thread in insertion order (the same run gives the same graph and
answers), proposes ``candidates`` neighbours with their exact distances, and the best by (distance,
entry) wins.
``bench scm`` reports its agreement with brute force next to the latencies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcrmp_data.errors import ConfigError


@dataclass(frozen=True)
class BankConfig:
    """Index settings (``SemanticCache`` passes them through)."""

    exact_below: int = 1024  # entries of a partition under which the numpy scan is used (exact)
    hnsw_m: int = 16  # HNSW graph degree
    ef_construction: int = 64  # HNSW build beam
    ef_search: int = 32  # HNSW search beam
    candidates: int = 8  # neighbours re-ranked exactly

    def __post_init__(self) -> None:
        for name in ("exact_below", "hnsw_m", "ef_construction", "ef_search", "candidates"):
            if getattr(self, name) < 1:
                raise ConfigError(f"scm.bank.{name}: must be >= 1, got {getattr(self, name)}")


class _Partition:
    """One first-level cell: its vectors, their bank positions, and an HNSW graph once large."""

    def __init__(self, dim: int, config: BankConfig) -> None:
        self.dim = dim
        self.config = config
        self.vectors = np.zeros((256, dim), dtype=np.float32)
        self.positions = np.zeros(256, dtype=np.int64)
        self.n = 0
        self.hnsw = None
        self._out: tuple[np.ndarray, np.ndarray] | None = None  # search output buffers

    def add(self, position: int, vector: np.ndarray) -> None:
        if self.n == len(self.vectors):
            self.vectors = np.concatenate([self.vectors, np.zeros_like(self.vectors)])
            self.positions = np.concatenate([self.positions, np.zeros_like(self.positions)])
        self.vectors[self.n] = vector
        self.positions[self.n] = position
        self.n += 1
        if self.hnsw is not None:
            self.hnsw.add(self.vectors[self.n - 1 : self.n])
        elif self.n >= self.config.exact_below:
            self.build()

    def build(self) -> None:
        import faiss

        faiss.omp_set_num_threads(1)
        index = faiss.IndexHNSWFlat(self.dim, self.config.hnsw_m)
        index.hnsw.efConstruction = self.config.ef_construction
        index.hnsw.efSearch = self.config.ef_search
        index.add(self.vectors[: self.n])
        self.hnsw = index

    def nearest(self, q: np.ndarray, exclude: int, exact: bool = False) -> tuple[int, float]:
        """(bank position, squared distance) of the nearest entry other than bank position ``exclude``."""
        if self.hnsw is None or exact:
            d2 = ((self.vectors[: self.n] - q) ** 2).sum(axis=1)
            if exclude >= 0:
                d2[self.positions[: self.n] == exclude] = np.inf
            i = int(np.argmin(d2))
            return (int(self.positions[i]), float(d2[i])) if np.isfinite(d2[i]) else (-1, np.inf)
        import faiss

        k = self.config.candidates + 1
        if self._out is None or self._out[0].shape[1] != k:
            self._out = (np.empty((1, k), dtype=np.float32), np.empty((1, k), dtype=np.int64))
        dist, idx = self._out
        query = np.ascontiguousarray(q.reshape(1, self.dim))
        # the low-level call into preallocated buffers: a fallback search is ~50 us, and the wrapper's
        # allocations and checks would be 10% of it
        self.hnsw.search_c(1, faiss.swig_ptr(query), k, faiss.swig_ptr(dist), faiss.swig_ptr(idx))
        best_pos, best_d2 = -1, np.inf
        positions = self.positions
        for d2, local in zip(dist[0].tolist(), idx[0].tolist(), strict=True):  # exact L2 of each candidate
            if local < 0:
                continue
            pos = int(positions[local])
            if pos != exclude and (d2 < best_d2 or (d2 == best_d2 and pos < best_pos)):
                best_pos, best_d2 = pos, d2
        return best_pos, best_d2


class NearestBank:
    """Vectors keyed by an integer condition key, partitioned by scenario; ``nearest(q, part)``."""

    def __init__(self, dim: int, config: BankConfig | None = None) -> None:
        self.dim = dim
        self.config = config or BankConfig()
        self._parts: dict[int, _Partition] = {}
        self._slot: dict[int, int] = {}

    def __len__(self) -> int:
        return len(self._slot)

    def position(self, key: int) -> int | None:
        """Entry position of a key, or None."""
        return self._slot.get(int(key))

    def add(self, key: int, vector: np.ndarray, part: int = 0) -> int:
        """Insert (or find) the entry of ``key`` in first-level cell ``part``; returns its position."""
        key = int(key)
        pos = self._slot.get(key)
        if pos is not None:
            return pos
        pos = len(self._slot)
        self._slot[key] = pos
        if part not in self._parts:
            self._parts[part] = _Partition(self.dim, self.config)
        self._parts[part].add(pos, np.asarray(vector, dtype=np.float32))
        return pos

    def add_many(self, keys: np.ndarray, vectors: np.ndarray, parts: np.ndarray) -> None:
        """Bulk insert (benchmarks): like ``add`` in order, with one HNSW build per large partition.

        Deterministic, but FAISS inserts a batch by graph level, so a graph can differ from adding
        the same entries one by one; runs use ``add`` (what they received, in order).
        """
        exact_below = self.config.exact_below
        self.config = BankConfig(**{**self.config.__dict__, "exact_below": 1 << 62})
        for part in self._parts.values():
            part.config = self.config
        try:
            for key, vec, part in zip(keys, vectors, parts, strict=True):
                self.add(int(key), vec, int(part))
        finally:
            self.config = BankConfig(**{**self.config.__dict__, "exact_below": exact_below})
            for p in self._parts.values():
                p.config = self.config
                if p.hnsw is None and p.n >= exact_below:
                    p.build()

    def nearest(self, query: np.ndarray, part: int = 0, exclude: int | None = None,
                exact: bool = False) -> tuple[int, float]:
        """(position, Euclidean distance) of the nearest entry other than ``exclude``; (-1, inf) if none.

        Searches the query's own partition; only when it holds no (other) entry, all the others.
        ``exact=True`` scans instead of using HNSW (the brute-force reference).
        """
        q = np.asarray(query, dtype=np.float32).reshape(self.dim)
        ex = -1 if exclude is None else int(exclude)
        own = self._parts.get(part)
        if own is not None:
            pos, d2 = own.nearest(q, ex, exact)
            if pos >= 0:
                return pos, float(np.sqrt(d2))
        best = (-1, np.inf)
        for other_part, other in sorted(self._parts.items()):
            if other_part == part:
                continue
            pos, d2 = other.nearest(q, ex, exact)
            if pos >= 0 and (d2, pos) < (best[1], best[0]):
                best = (pos, d2)
        return best[0], float(np.sqrt(best[1]))

    def brute_force(self, query: np.ndarray, exclude: int | None = None) -> tuple[int, float]:
        """The exact nearest over every entry by a full numpy scan of all partitions (the baseline)."""
        q = np.asarray(query, dtype=np.float32).reshape(self.dim)
        ex = -1 if exclude is None else int(exclude)
        best = (-1, np.inf)
        for part in self._parts.values():
            pos, d2 = part.nearest(q, ex, exact=True)
            if pos >= 0 and (d2, pos) < (best[1], best[0]):
                best = (pos, d2)
        return best[0], float(np.sqrt(best[1]))
