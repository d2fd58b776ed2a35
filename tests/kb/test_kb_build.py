"""KB artifacts: deterministic builds, the retrieval API, and clear errors for mismatched or damaged KBs."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import pytest

from hcrmp_data.kb.build import INDEX_FILE, build_kb
from hcrmp_data.kb.corpus import CorpusError
from hcrmp_data.kb.retrieval import KbError, KnowledgeBase
from tests.kb.conftest import make_passage
from tests.kb.openai_server import embeddings_server


def _writable(path: Path) -> None:
    os.chmod(path.parent, 0o755)
    os.chmod(path, 0o644)


def test_same_corpus_same_artifact_and_bytes(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    root = corpus_dir()
    first = build_kb(tmp_path / "h1", corpus=str(root), embedder="hash")
    again = build_kb(tmp_path / "h1", corpus=str(root), embedder="hash")
    other = build_kb(tmp_path / "h2", corpus=str(root), embedder="hash")
    assert first.created and not again.created
    assert first.artifact.id == again.artifact.id == other.artifact.id
    a, b = first.artifact.file(INDEX_FILE).read_bytes(), other.artifact.file(INDEX_FILE).read_bytes()
    assert a == b
    config = first.artifact.config
    assert config["corpus_sha256"] == first.corpus.sha256
    assert config["count"] == 6 and config["dim"] == 1024
    assert config["embedder"]["name"] == "hash" and config["embedder"]["revision"]
    assert first.artifact.summary["faiss_version"]
    assert first.artifact.manifest["packages"].get("faiss-cpu")


def test_rebuild_after_edit_writes_a_new_artifact(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    old = build_kb(tmp_path / "h", corpus=str(corpus_dir()), embedder="hash").artifact
    before = old.file(INDEX_FILE).read_bytes()
    edited = corpus_dir([make_passage(1), make_passage(2)])
    new = build_kb(tmp_path / "h", corpus=str(edited), embedder="hash").artifact
    assert new.id != old.id
    assert old.file(INDEX_FILE).read_bytes() == before  # the KB in use is untouched
    assert KnowledgeBase.open(None, tmp_path / "h").id == new.id  # latest


def test_search_api_returns_ids_scores_priors(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    artifact = build_kb(tmp_path / "h", corpus=str(corpus_dir()), embedder="hash").artifact
    kb = KnowledgeBase.open(artifact.id, tmp_path / "h")
    queries = ["child steps out from behind parked cars", "joining the motorway from a slip road"]
    batch = kb.search_batch(queries, k=3)
    assert [r.ids[0] for r in batch] == ["tst-004", "tst-003"]
    assert all(len(r.hits) == 3 and r.scores == sorted(r.scores, reverse=True) for r in batch)
    assert [kb.search(q, k=3).ids for q in queries] == [r.ids for r in batch]
    assert batch[0].priors[0].to_json() == {"safety": [0.4, 1.0]}
    assert batch[0].combined_prior().lo[0] == 0.4
    assert kb.search_batch([], k=3) == []
    assert KnowledgeBase.open(artifact.path, tmp_path / "h").id == artifact.id  # by path
    with pytest.raises(KbError, match="ask for at least one"):
        kb.search("x", k=0)


def test_minilm_build_is_deterministic(corpus_dir: Callable[..., Path], tmp_path: Path, minilm: object) -> None:
    root = str(corpus_dir())
    a = build_kb(tmp_path / "a", corpus=root, embedder="minilm").artifact
    b = build_kb(tmp_path / "b", corpus=root, embedder="minilm").artifact
    assert a.id == b.id
    assert a.file(INDEX_FILE).read_bytes() == b.file(INDEX_FILE).read_bytes()
    kb = KnowledgeBase.open(a.id, tmp_path / "a", embedder="minilm")
    assert kb.search("a kid runs out between parked vehicles", k=1).ids == ["tst-004"]
    assert kb.search("overtaking a slow car, is the passing lane clear", k=1).ids == ["tst-002"]


def test_embedder_mismatch_is_an_error(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    artifact = build_kb(tmp_path / "h", corpus=str(corpus_dir()), embedder="hash").artifact
    with pytest.raises(KbError, match="built with embedder 'hash', but 'minilm' was asked for"):
        KnowledgeBase.open(artifact.id, tmp_path / "h", embedder="minilm")


def test_tampered_or_truncated_index_is_an_error(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    artifact = build_kb(tmp_path / "h", corpus=str(corpus_dir()), embedder="hash").artifact
    index = artifact.file(INDEX_FILE)
    _writable(index)
    data = bytearray(index.read_bytes())
    data[-1] ^= 0xFF
    index.write_bytes(bytes(data))
    with pytest.raises(KbError, match="does not match the manifest .*tampered or truncated"):
        KnowledgeBase.open(artifact.id, tmp_path / "h")
    index.write_bytes(bytes(data[: len(data) // 2]))
    with pytest.raises(KbError, match="tampered or truncated"):
        KnowledgeBase.open(artifact.id, tmp_path / "h")
    index.unlink()
    with pytest.raises(KbError, match="missing from KB artifact"):
        KnowledgeBase.open(artifact.id, tmp_path / "h")


def test_manifest_count_mismatch_is_an_error(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    from hcrmp_data.store import Artifact

    artifact = build_kb(tmp_path / "h", corpus=str(corpus_dir()), embedder="hash").artifact
    manifest = json.loads((artifact.path / "manifest.json").read_text())
    manifest["config"]["count"] = 7  # a manifest that disagrees with its (intact) index
    with pytest.raises(KbError, match="index has 6 vectors of dimension 1024, the manifest says 7"):
        KnowledgeBase.open(Artifact(artifact.path, manifest), tmp_path / "h")


def test_no_kb_and_wrong_kind(tmp_path: Path) -> None:
    with pytest.raises(KbError, match="no KB artifact under .*build-kb"):
        KnowledgeBase.open(None, tmp_path / "empty")


def test_bad_corpus_writes_nothing(corpus_dir: Callable[..., Path], tmp_path: Path) -> None:
    root = corpus_dir([make_passage(1), make_passage(1)])
    with pytest.raises(CorpusError, match="duplicate id"):
        build_kb(tmp_path / "h", corpus=str(root), embedder="hash")
    assert not (tmp_path / "h" / "artifacts" / "kb").exists()


def test_openai_end_to_end_over_http(
    corpus_dir: Callable[..., Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "sk-never-stored")
    with embeddings_server() as server:
        result = build_kb(tmp_path / "h", corpus=str(corpus_dir()), embedder="openai", openai_base_url=server["url"])
        kb = KnowledgeBase.open(result.artifact.id, tmp_path / "h", embedder="openai")
        hits = kb.search("Keep at least a two second gap behind the car in front on fast roads.", k=1)
    assert result.artifact.config["dim"] == 8
    assert result.artifact.config["embedder"]["openai_base_url"] == server["url"]
    assert len(hits.hits) == 1 and -1.0 <= hits.scores[0] <= 1.0
    # the query went over HTTP too, normalised, with the key only in the Authorization header
    assert server["requests"][-1]["json"]["input"] == [
        "Keep at least a two second gap behind the car in front on fast roads."
    ]
    assert server["requests"][-1]["auth"] == "Bearer sk-never-stored"
    for path in result.artifact.path.rglob("*"):
        if path.is_file():
            assert b"sk-never-stored" not in path.read_bytes()
