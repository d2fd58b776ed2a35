"""BM25 (hcrmp_data.kb.lexical): hand-computed scores, and the same bytes whatever the batch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hcrmp_data.kb.lexical import Bm25

DOCS = ["cat sat", "cat cat dog", "bird"]  # tokens: [cat, sat], [cat, cat, dog], [bird]; avgdl = 2


def _term(tf: float, df: int, length: int, n: int = 3, avgdl: float = 2.0, k1: float = 1.2, b: float = 0.75) -> float:
    idf = math.log(1.0 + (n - df + 0.5) / (df + 0.5))
    return idf * tf * (k1 + 1.0) / (tf + k1 * (1.0 - b + b * length / avgdl))


def test_known_answers() -> None:
    bm = Bm25(DOCS)
    got = bm.scores(["cat", "dog bird", "cat cat the cat", "zebra"])
    cat = [_term(1, 2, 2), _term(2, 2, 3), 0.0]
    assert got[0] == pytest.approx(cat, abs=1e-12)
    assert got[0] == pytest.approx([0.470004, 0.566580, 0.0], abs=1e-6)  # ln 1.6 and ln 1.6 * 4.4 / 3.65
    assert got[1] == pytest.approx([0.0, _term(1, 1, 3), _term(1, 1, 1)], abs=1e-12)
    assert got[1] == pytest.approx([0.0, 0.814273, 1.233042], abs=1e-6)
    assert got[2] == pytest.approx(cat, abs=1e-12)  # repeated query terms and stop words count once / not at all
    assert not got[3].any()  # no known term: all zero
    assert got.dtype == np.float64 and got.shape == (4, 3)


def test_parameters_change_saturation_and_length_normalisation() -> None:
    flat = Bm25(DOCS, k1=1.2, b=0.0).scores(["cat"])[0]
    assert flat[0] == pytest.approx(_term(1, 2, 2, b=0.0)) and flat[1] == pytest.approx(_term(2, 2, 3, b=0.0))
    binary = Bm25(DOCS, k1=0.0).scores(["cat"])[0]  # k1 = 0: term frequency ignored
    assert binary[0] == pytest.approx(binary[1]) == pytest.approx(math.log(1.6))
    with pytest.raises(ValueError, match="k1"):
        Bm25(DOCS, k1=-1.0)
    with pytest.raises(ValueError, match="at least one document"):
        Bm25([])


def test_same_bytes_alone_and_in_a_batch() -> None:
    docs = [f"rule {i}: keep a safe gap behind the lorry and check mirrors before overtaking {i % 3}" for i in range(9)]
    bm = Bm25(docs)
    queries = ["safe gap behind a lorry", "mirrors overtaking", "rule 7", "nothing known here"]
    batch = bm.scores(queries)
    for i, query in enumerate(queries):
        assert bm.scores([query])[0].tobytes() == batch[i].tobytes()
    assert Bm25(docs).scores(queries).tobytes() == batch.tobytes()
