"""Corpus loading and validation: every bad input names file, line and field."""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import pytest

from hcrmp_data.kb.corpus import SCENARIOS, CorpusError, load_corpus
from tests.kb.conftest import SHIPPED_KB, make_passage, tiny_records, write_jsonl


def test_shipped_corpus_is_valid_and_covers_every_scenario() -> None:
    corpus = load_corpus(SHIPPED_KB)
    assert len(corpus) >= 150
    counts = Counter(s for p in corpus.passages for s in p.scenarios)
    assert set(counts) == set(SCENARIOS)
    assert min(counts.values()) >= 40
    assert corpus.ids() == sorted(corpus.ids())
    assert len({p.source for p in corpus.passages}) >= 15


def test_hash_ignores_file_layout_but_not_content(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    records = tiny_records()
    one = load_corpus(corpus_dir(records))
    split = tmp_path / "split"
    write_jsonl(split / "passages" / "x.jsonl", list(reversed(records[:3])))
    write_jsonl(split / "passages" / "y.jsonl", records[3:])
    assert load_corpus(split).sha256 == one.sha256
    edited = [dict(r) for r in records]
    edited[0]["prior"] = {"safety": [0.45, 1.0]}
    write_jsonl(split / "passages" / "x.jsonl", edited[:3])
    assert load_corpus(split).sha256 != one.sha256


def test_single_file_and_comments(tmp_path: Path) -> None:
    path = write_jsonl(tmp_path / "c.jsonl", ["// a comment", "", json.dumps(make_passage(1))])
    assert load_corpus(path).ids() == ["tst-001"]


def test_empty_corpus(corpus_dir: Callable[..., Path]) -> None:
    with pytest.raises(CorpusError, match="the corpus is empty"):
        load_corpus(corpus_dir(["// nothing here"]))


def test_no_files_and_missing_root(tmp_path: Path) -> None:
    (tmp_path / "passages").mkdir()
    with pytest.raises(CorpusError, match=r"no \*\.jsonl passage files"):
        load_corpus(tmp_path)
    with pytest.raises(CorpusError, match="no such corpus"):
        load_corpus(tmp_path / "absent")


def test_unreadable_file(tmp_path: Path) -> None:
    (tmp_path / "passages" / "broken.jsonl").mkdir(parents=True)  # a folder where a file should be
    with pytest.raises(CorpusError, match=r"broken\.jsonl: cannot read corpus file"):
        load_corpus(tmp_path)


def test_invalid_utf8_names_line(tmp_path: Path) -> None:
    path = tmp_path / "passages" / "a.jsonl"
    path.parent.mkdir(parents=True)
    path.write_bytes(json.dumps(make_passage(1)).encode() + b"\n\xff\xfe\n")
    with pytest.raises(CorpusError, match=r"a\.jsonl:2: not valid UTF-8"):
        load_corpus(tmp_path)


def test_malformed_json_names_file_and_line(corpus_dir: Callable[..., Path]) -> None:
    root = corpus_dir([make_passage(1), '{"id": "tst-002", "text": oops}'], name="bad.jsonl")
    with pytest.raises(CorpusError, match=r"bad\.jsonl:2: malformed JSON at column \d+"):
        load_corpus(root)


def test_duplicate_ids_name_both_places(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    corpus_dir([make_passage(1)], name="a.jsonl")
    root = corpus_dir(
        [make_passage(2), make_passage(1, text="Another rule text that is long enough here.")], name="b.jsonl"
    )
    with pytest.raises(
        CorpusError, match=r"b\.jsonl:2: field 'id': duplicate id 'tst-001', first defined at .*a\.jsonl:1"
    ):
        load_corpus(root)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"prior": None}, "missing field 'prior'"),
        ({"text": None}, "missing field 'text'"),
        ({"colour": "red"}, "unknown field 'colour'"),
        ({"id": "OVT_1"}, "field 'id': 'OVT_1' is not like 'ovt-012'"),
        ({"text": "too short"}, "field 'text': 9 characters"),
        ({"text": "x" * 901}, "field 'text': 901 characters"),
        ({"source": ""}, "field 'source': expected a non-empty string"),
        ({"jurisdiction": "mars"}, "field 'jurisdiction': 'mars' is not one of"),
        ({"kind": "law"}, "field 'kind': 'law' is not one of"),
        ({"tags": []}, "field 'tags': expected a non-empty list"),
        ({"tags": ["Bad Tag"]}, "field 'tags': 'Bad Tag' is not a lowercase"),
        ({"scenarios": ["roundabout"]}, "field 'scenarios': 'roundabout' is not one of"),
        ({"prior": {"safety": [0.5, 1.5]}}, r"field 'prior': safety: bounds \[0.5, 1.5\] must lie in \[0, 1\]"),
        ({"prior": {"safety": [0.7, 1.0], "comfort": [0.4, 1.0]}}, "field 'prior': lower bounds sum to 1.100"),
        (
            {"prior": {"safety": [0.0, 0.2], "efficiency": [0.0, 0.2], "comfort": [0.0, 0.2]}},
            "field 'prior': upper bounds sum to 0.600",
        ),
    ],
)
def test_bad_fields_are_named(corpus_dir: Callable[..., Path], overrides: dict, message: str) -> None:
    root = corpus_dir([make_passage(1), make_passage(2, **overrides)], name="p.jsonl")
    with pytest.raises(CorpusError, match=r"p\.jsonl:2: " + message):
        load_corpus(root)


def test_non_object_line(corpus_dir: Callable[..., Path]) -> None:
    with pytest.raises(CorpusError, match=r"a\.jsonl:1: expected a JSON object per line, got list"):
        load_corpus(corpus_dir(["[1, 2]"]))


def test_questions_are_optional_but_checked(corpus_dir: Callable[..., Path]) -> None:
    asked = ["How big a gap should I keep?", "  Is  two seconds enough? "]
    ok = load_corpus(corpus_dir([make_passage(1, questions=asked)]))
    assert ok.passages[0].questions == ("How big a gap should I keep?", "Is two seconds enough?")
    assert ok.passages[0].to_record()["questions"] == list(ok.passages[0].questions)
    plain = load_corpus(corpus_dir([make_passage(1)]))
    assert plain.passages[0].questions == () and "questions" not in plain.passages[0].to_record()
    assert plain.sha256 != ok.sha256  # questions are content: editing them makes a new KB
    with pytest.raises(CorpusError, match=r"a\.jsonl:1: field 'questions': 5 questions, at most 4"):
        load_corpus(corpus_dir([make_passage(1, questions=["Why?"] * 5)]))
    with pytest.raises(CorpusError, match=r"a\.jsonl:1: field 'questions': 'xxx.*' has 161 characters"):
        load_corpus(corpus_dir([make_passage(1, questions=["x" * 161])]))
    for bad in ([], "Why?", [1]):
        with pytest.raises(CorpusError, match=r"a\.jsonl:1: field 'questions': expected a non-empty list"):
            load_corpus(corpus_dir([make_passage(1, questions=bad)]))


def test_shipped_passages_all_carry_questions() -> None:
    corpus = load_corpus(SHIPPED_KB)
    assert all(1 <= len(p.questions) <= 4 for p in corpus.passages)


def test_situation_is_optional_but_checked(corpus_dir: Callable[..., Path]) -> None:
    ok = load_corpus(corpus_dir([make_passage(1, situation="Following a car on a wet road.")]))
    assert ok.passages[0].situation == "Following a car on a wet road."
    assert ok.passages[0].to_record()["situation"] == "Following a car on a wet road."
    assert "situation" not in load_corpus(corpus_dir([make_passage(1)])).passages[0].to_record()
    with pytest.raises(CorpusError, match=r"a\.jsonl:1: field 'situation': 201 characters"):
        load_corpus(corpus_dir([make_passage(1, situation="x" * 201)]))
