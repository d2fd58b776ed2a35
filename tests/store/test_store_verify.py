"""verify: a flipped byte is named by artifact and file; lineage and lock files are checked."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import Artifact, ArtifactWriter, Store
from hcrmp_data.store.verify import lock_document, read_lock, verify, write_lock

from .helpers import spec, steps_table


def _build(writer: ArtifactWriter) -> None:
    writer.write_table("steps", steps_table(20, 50))
    writer.write_bytes("policy.bin", bytes(range(256)) * 8)


def _pair(store: Store) -> tuple[Artifact, Artifact]:
    kb, _ = store.build(spec("tst_kb", config={"dim": 8}, determinism="exact"), _build)
    rollout, _ = store.build(spec(inputs=(kb.id,)), _build)
    return kb, rollout


def _flip_byte(path: Path, offset: int) -> None:
    os.chmod(path, 0o644)
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


def _problems(report: object) -> list[tuple[str, str | None, str]]:
    return [(c.id, p.file, p.message) for c in report.checks for p in c.problems]  # type: ignore[attr-defined]


def test_clean_store_verifies(store: Store) -> None:
    _pair(store)
    report = verify(None, store)
    assert report.ok and len(report.checks) == 2 and report.failures() == []


@pytest.mark.parametrize("target", ["policy.bin", "steps.parquet"])
def test_flipped_byte_is_named(store: Store, target: str) -> None:
    kb, rollout = _pair(store)
    path = rollout.path / target
    _flip_byte(path, path.stat().st_size // 2)
    report = verify(None, store)
    assert not report.ok
    [(artifact_id, file, message)] = _problems(report)
    assert (artifact_id, file) == (rollout.id, target)
    assert "content hash differs" in message or "cannot be read" in message
    assert report.failures()[0].startswith(f"{rollout.id}: {target}: ")
    assert verify(kb.id, store).ok, "the untouched input still verifies on its own"


def test_a_changed_value_in_a_valid_parquet_file_is_caught(store: Store) -> None:
    _, rollout = _pair(store)
    path = rollout.path / "steps.parquet"
    table = pq.read_table(path)
    speeds = pa.array(table["speed"].to_pylist()[:-1] + [123.0], pa.float32())
    changed = table.set_column(2, "speed", speeds)
    os.chmod(path, 0o644)
    pq.write_table(changed, path)
    [(_, file, message)] = _problems(verify(rollout.id, store))
    assert file == "steps.parquet" and "content hash differs" in message


def test_rewriting_parquet_with_other_settings_still_verifies(store: Store) -> None:
    _, rollout = _pair(store)
    path = rollout.path / "steps.parquet"
    table = pq.read_table(path)
    os.chmod(path, 0o644)
    pq.write_table(table, path, compression="gzip", row_group_size=7, use_dictionary=False)
    assert verify(rollout.id, store).ok


def test_missing_extra_and_tampered_files(store: Store) -> None:
    kb, rollout = _pair(store)
    (rollout.path / "policy.bin").unlink()
    (rollout.path / "stray.txt").write_text("not in the manifest")
    manifest_path = kb.path / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["config"]["dim"] = 9  # the id no longer describes the content
    os.chmod(manifest_path, 0o644)
    manifest_path.write_text(json.dumps(manifest))
    problems = _problems(verify(None, store))
    assert (rollout.id, "policy.bin", "file is missing") in problems
    assert (rollout.id, "stray.txt", "file is not in the manifest") in problems
    assert any(
        a == kb.id and f == "manifest.json" and "does not match its config" in m for a, f, m in problems
    )


def test_lineage_requires_inputs(store: Store) -> None:
    kb, rollout = _pair(store)
    store.remove(kb.id)
    [(artifact_id, file, message)] = _problems(verify(rollout.id, store))
    assert artifact_id == rollout.id and file is None and f"input {kb.id} is not present" in message
    relaxed = verify(rollout.id, store, allow_missing_inputs=True)
    assert relaxed.ok and relaxed.checks[0].warnings


def test_verify_one_artifact_checks_its_inputs_too(store: Store) -> None:
    kb, rollout = _pair(store)
    _flip_byte(kb.path / "policy.bin", 3)
    report = verify(rollout.id, store)
    assert {c.id for c in report.checks} == {kb.id, rollout.id}
    assert [(a, f) for a, f, _ in _problems(report)] == [(kb.id, "policy.bin")]


def test_verify_a_directory_outside_the_store(store: Store, tmp_path: Path) -> None:
    import shutil

    _, rollout = _pair(store)
    shipped = tmp_path / "checkpoints" / rollout.id
    shutil.copytree(rollout.path, shipped)
    assert verify(str(shipped.parent), Store(tmp_path / "empty"), allow_missing_inputs=True).ok
    assert verify(str(shipped), store).ok
    (tmp_path / "nothing").mkdir()
    with pytest.raises(HcrmpError, match="no artifacts"):
        verify(str(tmp_path / "nothing"), store)


def test_lock_match_mismatch_missing_and_unlocked(store: Store, tmp_path: Path) -> None:
    kb, rollout = _pair(store)
    lock = write_lock(verify(None, store), tmp_path / "hcrmp.lock.json")
    report = verify(None, store, lock=lock)
    assert report.ok
    doc = report.to_dict()["lock"]
    assert doc["match"] == {"exact": [kb.id], "platform": [rollout.id]}

    pinned = read_lock(lock)
    pinned["artifacts"][kb.id]["content_hash"] = "sha256:" + "0" * 64
    pinned["artifacts"][kb.id]["files"]["policy.bin"] = "sha256:" + "0" * 64
    pinned["artifacts"]["hints-0123456789abcdef"] = dict(pinned["artifacts"][kb.id], kind="hints")
    del pinned["artifacts"][rollout.id]
    lock.write_text(json.dumps(pinned))
    report = verify(None, store, lock=lock)
    assert not report.ok
    doc = report.to_dict()["lock"]
    assert doc["mismatch"] == [kb.id] and doc["missing"] == ["hints-0123456789abcdef"]
    assert doc["unlocked"] == [rollout.id]
    assert any(f.startswith(f"{kb.id}: file policy.bin differs from the lock") for f in report.failures())


def test_platform_dependent_artifacts_may_differ_on_another_platform(store: Store, tmp_path: Path) -> None:
    kb, rollout = _pair(store)
    pinned = lock_document(verify(None, store))
    for artifact_id in (kb.id, rollout.id):  # as if built elsewhere, with other results
        entry = pinned["artifacts"][artifact_id]
        entry["content_hash"] = "sha256:" + "1" * 64
        entry["platform_key"] = "f" * 16
        entry["platform"] = dict(
            entry["platform"], versions=dict(entry["platform"]["versions"], torch="9.9.9")
        )
    lock = tmp_path / "other-platform.lock.json"
    lock.write_text(json.dumps(pinned))
    report = verify(None, store, lock=lock)
    by_id = {c.id: c for c in report.checks}
    assert by_id[rollout.id].lock == "platform-differs" and "torch 9.9.9 vs" in str(
        by_id[rollout.id].lock_detail
    )
    assert by_id[kb.id].lock == "mismatch", "an exact stage must match on any platform"
    assert report.failures() == [f"{kb.id}: {by_id[kb.id].lock_detail}"]
    strict = verify(None, store, lock=lock, strict_platform=True)
    assert len(strict.failures()) == 2


def test_evaluations_on_another_platform_are_compared_by_metric(store: Store, tmp_path: Path) -> None:
    row = {"method": "hcrmp", "SR": 60.0, "SR_lo": 40.0, "SR_hi": 80.0, "CR": 20.0, "CR_lo": 5.0, "CR_hi": 35.0}

    def build_eval(writer: ArtifactWriter) -> None:
        _build(writer)
        writer.set_summary({"metrics": [row]})

    ev, _ = store.build(spec("tst_eval", config={"episodes": 20}), build_eval)
    pinned = lock_document(verify(None, store))
    assert pinned["artifacts"][ev.id]["metrics"] == {"hcrmp": {"SR": [60.0, 40.0, 80.0], "CR": [20.0, 5.0, 35.0]}}
    entry = pinned["artifacts"][ev.id]
    entry["content_hash"], entry["platform_key"] = "sha256:" + "1" * 64, "f" * 16  # as if built elsewhere
    for locked_sr, expected in ((55.0, "metric-match"), (90.0, "metric-mismatch")):
        entry["metrics"]["hcrmp"]["SR"] = [locked_sr, locked_sr - 10, locked_sr + 10]
        lock = tmp_path / f"lock-{locked_sr}.json"
        lock.write_text(json.dumps(pinned))
        report = verify(None, store, lock=lock)
        check = next(c for c in report.checks if c.id == ev.id)
        assert check.lock == expected, check.lock_detail
        assert report.ok == (expected == "metric-match")
        assert report.to_dict()["lock"][expected.replace("-", "_")] == [ev.id]
    assert "SR 60 outside the locked CI [80, 100]" in check.lock_detail


def test_lock_is_not_written_for_a_failing_store_and_bad_locks_are_explained(
    store: Store, tmp_path: Path
) -> None:
    _, rollout = _pair(store)
    _flip_byte(rollout.path / "policy.bin", 0)
    with pytest.raises(HcrmpError, match="not writing a lock file"):
        write_lock(verify(None, store), tmp_path / "lock.json")
    with pytest.raises(HcrmpError, match="no such file; write one with"):
        verify(None, store, lock=tmp_path / "absent.json")
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(HcrmpError, match="not an hcrmp-data lock file"):
        verify(None, store, lock=tmp_path / "bad.json")


def test_unpinned_threads_are_recorded_and_warned(store: Store, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        monkeypatch.delenv(var, raising=False)
    loose, _ = store.build(spec(config={"threads": "loose"}), _build)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        monkeypatch.setenv(var, "1")
    if "torch" in sys.modules:
        monkeypatch.setattr(sys.modules["torch"], "get_num_threads", lambda: 1)
    pinned, _ = store.build(spec(config={"threads": "pinned"}), _build)
    assert loose.manifest["policy"]["threads_pinned"] is False
    assert pinned.manifest["policy"]["threads_pinned"] is True
    assert pinned.manifest["platform"]["threads"]["OMP_NUM_THREADS"] == "1"
    warnings = {c.id: c.warnings for c in verify(None, store).checks}
    assert any("without pinned threads" in w for w in warnings[loose.id])
    assert not any("pinned threads" in w for w in warnings[pinned.id])
