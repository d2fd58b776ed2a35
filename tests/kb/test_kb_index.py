"""Exact FAISS search: matches brute force, and equal scores are broken by id (= position)."""

from __future__ import annotations

import numpy as np

from hcrmp_data.kb.index import build_flat_index, search


def _unit(rows: np.ndarray) -> np.ndarray:
    return (rows / np.linalg.norm(rows, axis=1, keepdims=True)).astype(np.float32)


def test_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    docs, queries = _unit(rng.normal(size=(50, 16))), _unit(rng.normal(size=(7, 16)))
    ranked = search(build_flat_index(docs), queries, 5)
    scores = queries @ docs.T
    for row, r in enumerate(ranked):
        assert list(r.positions) == list(np.argsort(-scores[row], kind="stable")[:5])
        assert np.allclose(r.scores, np.sort(scores[row])[::-1][:5], atol=1e-6)


def test_ties_are_broken_by_position_even_beyond_the_fetch_margin() -> None:
    docs = np.zeros((40, 4), dtype=np.float32)
    docs[:, 0] = 1.0  # forty identical vectors: every score ties
    ranked = search(build_flat_index(docs), docs[:1], 3)
    assert ranked[0].positions == (0, 1, 2)
    docs[30] = _unit(np.array([[2.0, 1.0, 0.0, 0.0]]))[0]  # one worse vector in the middle
    ranked = search(build_flat_index(docs), docs[:1], 40)
    assert ranked[0].positions[:3] == (0, 1, 2) and ranked[0].positions[-1] == 30


def test_k_larger_than_index() -> None:
    docs = _unit(np.eye(3, dtype=np.float32))
    assert search(build_flat_index(docs), docs[:1], 10)[0].positions == (0, 1, 2)
