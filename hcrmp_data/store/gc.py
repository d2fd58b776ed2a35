"""Garbage collection: unfinished builds always, unreachable artifacts only when asked.

Roots are what you keep: ``--keep ID`` (repeatable), every id in ``--keep-lock FILE``, and, unless
``keep_latest=False``, the latest artifact of each kind. Everything an artifact was built from
(its inputs, transitively) is reachable from it and kept too.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store.store import LOCK_SUFFIX, Store, exclusive, is_locked
from hcrmp_data.store.verify import read_lock


@dataclass
class GcReport:
    """What gc removed (or would remove, with ``dry_run``) and what it kept."""

    dry_run: bool
    removed_temp: list[dict[str, Any]] = field(default_factory=list)
    busy_temp: list[str] = field(default_factory=list)
    removed_artifacts: list[dict[str, Any]] = field(default_factory=list)
    roots: list[str] = field(default_factory=list)
    kept: list[str] = field(default_factory=list)

    @property
    def freed_bytes(self) -> int:
        return sum(e["bytes"] for e in self.removed_temp) + sum(e["bytes"] for e in self.removed_artifacts)

    def to_dict(self) -> dict[str, Any]:
        return {
            "dry_run": self.dry_run,
            "removed_temp": self.removed_temp,
            "busy_temp": self.busy_temp,
            "removed_artifacts": self.removed_artifacts,
            "roots": self.roots,
            "kept": self.kept,
            "freed_bytes": self.freed_bytes,
        }


def reachable(store: Store, roots: Iterable[str]) -> set[str]:
    """Ids of ``roots`` and of everything they were built from."""
    seen: set[str] = set()
    stack = list(roots)
    while stack:
        artifact_id = stack.pop()
        if artifact_id in seen or not store.exists(artifact_id):
            continue
        seen.add(artifact_id)
        stack.extend(store.open(artifact_id).inputs)
    return seen


def gc(
    store: Store,
    *,
    unreachable: bool = False,
    keep: Iterable[str] = (),
    keep_locks: Iterable[str | Path] = (),
    keep_latest: bool = True,
    dry_run: bool = False,
) -> GcReport:
    """Remove idle temp directories and, with ``unreachable``, artifacts no root needs."""
    report = GcReport(dry_run=dry_run)
    for temp in store.temp_dirs():
        if temp.busy:
            report.busy_temp.append(temp.id)
            continue
        if not dry_run:
            lock = store.tmp_root / f"{temp.id}{LOCK_SUFFIX}"
            try:
                with exclusive(lock, temp.id):  # a build starting now waits for us, or we skip it
                    shutil.rmtree(temp.path)
                    lock.unlink(missing_ok=True)
            except HcrmpError:
                report.busy_temp.append(temp.id)
                continue
        report.removed_temp.append({"id": temp.id, "path": str(temp.path), "bytes": temp.nbytes})
    if store.tmp_root.is_dir() and not dry_run:
        for lock in store.tmp_root.glob(f"*{LOCK_SUFFIX}"):
            if not (store.tmp_root / lock.name[: -len(LOCK_SUFFIX)]).exists() and not is_locked(lock):
                lock.unlink(missing_ok=True)
    if not unreachable:
        return report

    roots = [store.resolve(k) for k in keep]
    for lock_file in keep_locks:
        roots.extend(i for i in read_lock(Path(lock_file))["artifacts"] if store.exists(i))
    if keep_latest:
        roots.extend(a.id for a in (store.latest(k) for k in store.kinds()) if a is not None)
    report.roots = sorted(set(roots))
    keep_ids = reachable(store, report.roots)
    report.kept = sorted(keep_ids)
    for artifact in store.list():
        if artifact.id in keep_ids:
            continue
        entry = {"artifact": artifact.id, "path": str(artifact.path), "bytes": artifact.nbytes}
        if not dry_run:
            entry["bytes"] = store.remove(artifact.id)
        report.removed_artifacts.append(entry)
    return report
