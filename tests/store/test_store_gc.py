"""gc: idle unfinished builds go; artifacts go only when asked and no kept root needs them."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import ArtifactWriter, Store
from hcrmp_data.store.gc import gc, reachable
from hcrmp_data.store.store import exclusive
from hcrmp_data.store.verify import verify, write_lock

from .helpers import spec, steps_table


def _crash(writer: ArtifactWriter) -> None:
    writer.write_table("steps", steps_table())
    raise RuntimeError("crash")


def _blob(writer: ArtifactWriter) -> None:
    writer.write_bytes("x.bin", b"x" * 10)


def test_gc_removes_idle_temp_dirs_but_not_busy_ones(store: Store) -> None:
    idle, busy = spec(config={"seed": 1}), spec(config={"seed": 2})
    for s in (idle, busy):
        with pytest.raises(RuntimeError):
            store.build(s, _crash)
    with exclusive(store.tmp_root / f"{busy.id}.lock", busy.id):
        dry = gc(store, dry_run=True)
        assert [t["id"] for t in dry.removed_temp] == [idle.id] and dry.busy_temp == [busy.id]
        assert len(store.temp_dirs()) == 2
        report = gc(store)
    assert [t["id"] for t in report.removed_temp] == [idle.id] and report.freed_bytes > 0
    assert [t.id for t in store.temp_dirs()] == [busy.id]
    assert not (store.tmp_root / f"{idle.id}.lock").exists()


def _lineage(store: Store) -> dict[str, str]:
    kb_old, _ = store.build(spec("tst_kb", config={"v": 1}), _blob)
    kb, _ = store.build(spec("tst_kb", config={"v": 2}), _blob)
    ro_old, _ = store.build(spec(config={"seed": 1}, inputs=(kb_old.id,)), _blob)
    ro, _ = store.build(spec(config={"seed": 2}, inputs=(kb.id,)), _blob)
    return {"kb_old": kb_old.id, "kb": kb.id, "ro_old": ro_old.id, "ro": ro.id}


def test_unreachable_keeps_latest_of_each_kind_and_their_inputs(store: Store) -> None:
    ids = _lineage(store)
    assert reachable(store, [ids["ro_old"]]) == {ids["ro_old"], ids["kb_old"]}
    report = gc(store, unreachable=True)
    assert report.roots == sorted([ids["kb"], ids["ro"]])
    assert {e["artifact"] for e in report.removed_artifacts} == {ids["kb_old"], ids["ro_old"]}
    assert {a.id for a in store.list()} == {ids["kb"], ids["ro"]}
    assert verify(None, store).ok


def test_keep_roots_protect_their_lineage(store: Store, tmp_path: Path) -> None:
    ids = _lineage(store)
    report = gc(store, unreachable=True, keep=[ids["ro_old"]], keep_latest=False, dry_run=True)
    assert {e["artifact"] for e in report.removed_artifacts} == {ids["kb"], ids["ro"]}
    assert len(store.list()) == 4, "dry run removes nothing"
    lock = write_lock(verify(ids["ro"], store), tmp_path / "lock.json")
    gc(store, unreachable=True, keep_locks=[lock], keep_latest=False)
    assert {a.id for a in store.list()} == {ids["kb"], ids["ro"]}


def test_unknown_keep_is_an_error(store: Store) -> None:
    with pytest.raises(HcrmpError, match="no artifact 'kb-ffff'"):
        gc(store, unreachable=True, keep=["kb-ffff"])
