"""Retrieval metrics against hand-computed answers, and eval-set validation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hcrmp_data.kb.corpus import CorpusError, load_corpus
from hcrmp_data.kb.evaluate import EvalQuery, evaluate, load_queries
from tests.kb.conftest import SHIPPED_KB, write_jsonl


class _FakeKb:
    """Returns fixed rankings, so the metrics can be checked by hand."""

    class embedder:  # noqa: N801 (mimics the attribute of KnowledgeBase)
        name = "fake"
        revision = "r1"

    def __init__(self, rankings: list[list[str]]) -> None:
        self.rankings = rankings

    def rank_all(self, queries: list[str]) -> list[list[str]]:
        return self.rankings


def test_metrics_known_answers() -> None:
    queries = [
        EvalQuery("q1", "a", "natural", "merging", ("p1", "p9")),  # p1 at rank 1, p9 at 5
        EvalQuery("q2", "b", "structured", "merging", ("p3", "p4", "p5", "p6")),  # 2 of top 3 relevant
        EvalQuery("q3", "c", "natural", "trilemma", ("p8",)),  # first relevant at rank 4: a miss
    ]
    rankings = [
        ["p1", "p2", "p3", "p4", "p9"],
        ["p3", "p7", "p4", "p5", "p6"],
        ["p1", "p2", "p3", "p8", "p9"],
    ]
    report = evaluate(_FakeKb(rankings), queries, k=3)
    m = report.metrics()
    assert m["hit@3"] == pytest.approx(2 / 3, abs=1e-4)
    # recall: q1 1/min(3,2)=0.5, q2 2/3, q3 0 -> mean 0.3889
    assert m["recall@3"] == pytest.approx((0.5 + 2 / 3 + 0) / 3, abs=1e-4)
    # MRR: 1, 1, 1/4
    assert m["mrr"] == pytest.approx((1 + 1 + 0.25) / 3, abs=1e-4)
    assert report.metrics("structured")["hit@3"] == 1.0
    assert [miss["query"] for miss in report.misses()] == ["q3"]


def test_shipped_eval_set_is_valid() -> None:
    corpus = load_corpus(SHIPPED_KB)
    queries = load_queries(SHIPPED_KB / "eval" / "queries.jsonl", corpus)
    assert len(queries) >= 60
    assert {q.style for q in queries} == {"natural", "structured", "rendered"}
    assert sum(q.split == "test" for q in queries) >= 40
    assert {q.scenario for q in queries} == {"overtaking", "merging", "trilemma", "occluded_pedestrian"}
    texts = {p.text.lower() for p in corpus.passages}
    for q in queries:
        assert q.text.lower() not in texts
        assert not any(q.text.lower() in t or t in q.text.lower() for t in texts)


def _eval_files(tmp_path: Path, queries: list[dict], groups: list[dict] | None = None) -> Path:
    path = write_jsonl(tmp_path / "eval" / "queries.jsonl", queries)
    if groups is not None:
        write_jsonl(tmp_path / "eval" / "groups.jsonl", groups)
    return path


def test_groups_expand_and_unknowns_fail(tmp_path: Path) -> None:
    corpus = load_corpus(SHIPPED_KB)
    q = {"id": "q1", "text": "a lane ends ahead", "style": "natural", "scenario": "merging"}
    groups = [{"group": "zip", "description": "zip merge", "passages": ["mrg-008", "mrg-012"]}]
    path = _eval_files(tmp_path, [{**q, "relevant": ["@zip", "mrg-005"]}], groups)
    assert load_queries(path, corpus)[0].relevant == ("mrg-008", "mrg-012", "mrg-005")
    path = _eval_files(tmp_path, [{**q, "relevant": ["@nope"]}], groups)
    with pytest.raises(CorpusError, match="queries.jsonl:1: field 'relevant': no group 'nope'"):
        load_queries(path, corpus)
    path = _eval_files(tmp_path, [{**q, "relevant": ["zzz-001"]}], groups)
    with pytest.raises(CorpusError, match="'zzz-001' is not a passage id"):
        load_queries(path, corpus)
    path = _eval_files(tmp_path, [{**q, "relevant": ["mrg-008"]}, {**q, "relevant": ["mrg-008"]}], groups)
    with pytest.raises(CorpusError, match="queries.jsonl:2: field 'id': duplicate query id 'q1'"):
        load_queries(path, corpus)
    bad_group = [{"group": "g", "description": "d", "passages": ["nope-001"]}]
    path = _eval_files(tmp_path, [{**q, "relevant": ["mrg-008"]}], bad_group)
    with pytest.raises(CorpusError, match="groups.jsonl:1: field 'passages': 'nope-001'"):
        load_queries(path, corpus)


def test_copied_passage_text_is_rejected(tmp_path: Path) -> None:
    corpus = load_corpus(SHIPPED_KB)
    text = corpus.passages[0].text
    row = {"id": "q1", "text": text, "style": "natural", "scenario": "merging", "relevant": [corpus.ids()[0]]}
    with pytest.raises(CorpusError, match="copies a passage"):
        load_queries(write_jsonl(tmp_path / "q.jsonl", [json.dumps(row)]), corpus)


def test_split_and_style_are_checked(tmp_path: Path) -> None:
    corpus = load_corpus(SHIPPED_KB)
    row = {"id": "q1", "text": "a lane ends", "style": "rendered", "scenario": "merging", "relevant": ["mrg-008"]}
    assert load_queries(_eval_files(tmp_path, [row]), corpus)[0].split == "dev"
    bad = {**row, "split": "train"}
    with pytest.raises(CorpusError, match="field 'split': 'train' is not one of dev, test"):
        load_queries(_eval_files(tmp_path, [bad]), corpus)
    bad = {**row, "style": "poem"}
    with pytest.raises(CorpusError, match="field 'style': 'poem'"):
        load_queries(_eval_files(tmp_path, [bad]), corpus)


def test_minilm_quality_does_not_regress(minilm: object) -> None:
    """A regression guard on the shipped corpus (docs/kb.md has the measured numbers)."""
    from hcrmp_data.kb.retrieval import KnowledgeBase

    corpus = load_corpus(SHIPPED_KB)
    queries = load_queries(SHIPPED_KB / "eval" / "queries.jsonl", corpus)
    report = evaluate(KnowledgeBase.from_corpus(corpus, minilm), queries)
    assert report.embedder == "minilm"  # the fused ranking (BM25 + cosine), docs/kb.md
    dev, test = report.metrics(split="dev"), report.metrics(split="test")
    assert dev["hit@3"] >= 0.93 and dev["recall@3"] >= 0.57
    assert test["hit@3"] >= 0.85 and test["recall@3"] >= 0.49
