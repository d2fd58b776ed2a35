"""Pruned artifacts (``store.prune``): same id and content hash, listed files may be absent, everything
else still checked; a merge fills a pruned copy back in from a whole one."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import Store
from hcrmp_data.store.artifact import PRUNED_NAME, pruned_files
from hcrmp_data.store.merge import merge_stores
from hcrmp_data.store.prune import prune
from hcrmp_data.store.verify import verify
from tests.store.helpers import spec, steps_table


def _build(store: Store) -> Path:
    def fill(writer):  # type: ignore[no-untyped-def]
        writer.write_table("steps", steps_table())
        writer.write_bytes("state/optimizer.bin", b"\x01" * 4096)
        writer.write_bytes("state/weights.bin", b"\x02" * 512)

    artifact, _ = store.build(spec(), fill)
    return artifact.path


def _checks(store: Store) -> dict:
    report = verify(None, store)
    return {c.id: c for c in report.checks}


def test_a_pruned_artifact_keeps_its_id_and_verifies_with_a_warning(store: Store) -> None:
    path = _build(store)
    manifest_before = (path / "manifest.json").read_bytes()
    assert prune(path, {"state/optimizer.bin": "resume-only state"}) == ["state/optimizer.bin"]
    assert not (path / "state/optimizer.bin").exists()
    assert (path / "manifest.json").read_bytes() == manifest_before
    assert pruned_files(path) == {"state/optimizer.bin": "resume-only state"}
    check = _checks(store)[path.name]
    assert check.ok, check.problems
    assert any("pruned (resume-only state)" in w for w in check.warnings)
    assert not list(path.parent.glob(".*.tmp"))  # the marker's temp file was renamed into place


def test_reading_a_pruned_table_says_it_was_left_out(store: Store) -> None:
    path = _build(store)
    artifact = store.open(path.name)
    (table,) = artifact.manifest["tables"]["steps"]["files"]
    prune(path, {table: "per-step log"})
    with pytest.raises(HcrmpError, match="table 'steps' was left out of this copy \\(per-step log\\)"):
        store.open(path.name).table("steps")
    assert store.open(path.name).file("state/weights.bin").read_bytes() == b"\x02" * 512


def test_files_that_remain_are_still_checked(store: Store) -> None:
    path = _build(store)
    prune(path, {"state/optimizer.bin": "resume-only state"})
    weights = path / "state/weights.bin"
    weights.chmod(0o644)
    weights.write_bytes(b"\x03" * 512)
    problems = _checks(store)[path.name].problems
    assert [p.file for p in problems] == ["state/weights.bin"]


def test_an_unlisted_missing_file_is_still_a_problem(store: Store) -> None:
    path = _build(store)
    prune(path, {"state/optimizer.bin": "resume-only state"})
    (path / "state/weights.bin").unlink()
    problems = _checks(store)[path.name].problems
    assert [(p.file, p.message) for p in problems] == [("state/weights.bin", "file is missing")]


def test_pruning_a_file_the_manifest_lacks_removes_nothing(store: Store) -> None:
    path = _build(store)
    with pytest.raises(HcrmpError, match="no file 'state/nope.bin'"):
        prune(path, {"state/optimizer.bin": "x", "state/nope.bin": "x"})
    assert (path / "state/optimizer.bin").is_file() and not (path / PRUNED_NAME).exists()


def test_a_malformed_marker_is_reported(store: Store) -> None:
    path = _build(store)
    (path / PRUNED_NAME).write_text('{"files": ["state/optimizer.bin"]}')
    problems = _checks(store)[path.name].problems
    assert problems and problems[0].file == PRUNED_NAME and "malformed" in problems[0].message


def test_merge_copies_a_pruned_artifact_and_a_whole_copy_fills_it_in(tmp_path: Path) -> None:
    whole, shipped, user = Store(tmp_path / "whole"), Store(tmp_path / "shipped"), Store(tmp_path / "user")
    path = _build(whole)
    merge_stores(shipped, [whole.home])
    prune(shipped.path_for(path.name), {"state/optimizer.bin": "resume-only state"})

    report = merge_stores(user, [shipped.home])
    assert report.copied == [path.name]
    assert not (user.path_for(path.name) / "state/optimizer.bin").exists()

    report = merge_stores(user, [whole.home])
    assert report.filled == [path.name] and not report.copied
    filled = user.path_for(path.name)
    assert (filled / "state/optimizer.bin").read_bytes() == b"\x01" * 4096
    assert not (filled / PRUNED_NAME).exists()
    check = _checks(user)[path.name]
    assert check.ok and not any("pruned" in w for w in check.warnings)
    assert merge_stores(user, [shipped.home]).same == [path.name]  # a pruned source never replaces a whole copy


def test_one_merge_offered_a_pruned_and_a_whole_copy_takes_the_whole_one(tmp_path: Path) -> None:
    whole, shipped, user = Store(tmp_path / "whole"), Store(tmp_path / "shipped"), Store(tmp_path / "user")
    path = _build(whole)
    merge_stores(shipped, [whole.home])
    prune(shipped.path_for(path.name), {"state/optimizer.bin": "resume-only state"})

    report = merge_stores(user, [shipped.home, whole.home])
    assert report.copied == [path.name] and not report.filled and not report.same
    assert (user.path_for(path.name) / "state/optimizer.bin").read_bytes() == b"\x01" * 4096
    assert not (user.path_for(path.name) / PRUNED_NAME).exists()
