"""Merge other stores into this one: how the shards of a profile (``repro --shard i/n``) meet again.

Artifacts are immutable and named by what built them, so merging is copying the ones this store
lacks. A source store may come from anywhere, so every incoming artifact is verified first (hashes,
id, lineage, no manifest entry or symbolic link leading out of its folder) and nothing is copied
unless all of them pass. Each is then copied into the temp area and renamed into place, so a killed
merge leaves nothing that looks complete. An id present on both sides is left as it is; when its
content hash differs (two platforms built it) the merge says so and keeps this side. The one
exception: a pruned artifact here (``store.prune``) is replaced by a whole one of the same content
hash, so merging the store that trained the shipped checkpoints restores their optimizer state.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store.artifact import Artifact, pruned_files
from hcrmp_data.store.store import Store, _make_read_only
from hcrmp_data.store.writer import fsync_dir


@dataclass
class MergeReport:
    """What a merge did, per source store."""

    copied: list[str] = field(default_factory=list)  # ids new here
    same: list[str] = field(default_factory=list)  # ids already here with the same content hash
    differs: list[str] = field(default_factory=list)  # ids here with another content hash (kept this side's)
    filled: list[str] = field(default_factory=list)  # pruned here, replaced by the source's whole copy

    def to_dict(self) -> dict[str, Any]:
        return {"copied": self.copied, "same": self.same, "differs": self.differs, "filled": self.filled}


def merge_stores(into: Store, sources: list[str | os.PathLike[str]], allow_missing_inputs: bool = False,
                 only: Collection[str] | None = None) -> MergeReport:
    """Copy every finished artifact of ``sources`` (homes) that ``into`` lacks, once all of them verify.

    ``only``: copy just these ids (e.g. a run's checkpoints and the hints they replay).

    ``allow_missing_inputs``: accept artifacts whose inputs are in neither store (a partial store
    such as the shipped ``checkpoints/``: checkpoints and their hints, not the rollouts behind those).

    Raises:
        HcrmpError: naming the first incoming artifact that fails verification (or a source that is
            no store); nothing has been copied then.
    """
    report = MergeReport()
    stores = [Store(src) for src in sources]
    for src in stores:
        if src.root.resolve() == into.root.resolve():
            raise HcrmpError(f"merge: {src.home} is the target store itself; name other homes")
        if not src.root.is_dir():
            raise HcrmpError(f"merge: {src.home} has no artifacts/ folder; is it a hcrmp-data home?")
    try:
        plan = _plan(into, stores, only, report)
    except HcrmpError as exc:
        raise HcrmpError(f"merge: {exc}; nothing was copied, {into.home} is unchanged") from exc
    _check_incoming(into, plan, allow_missing_inputs)
    for _, artifact, fill in plan:
        _copy_in(into, artifact.path, artifact.id)
        (report.filled if fill else report.copied).append(artifact.id)
    return report


def _plan(into: Store, stores: list[Store], only: Collection[str] | None,
          report: MergeReport) -> list[tuple[Store, Artifact, bool]]:
    """``(source, artifact, fills a pruned copy)`` to copy, inputs first; the rest goes to ``same``/``differs``.

    An id offered twice is copied once: a whole copy is preferred to a pruned one of the same content.
    """
    plan: list[tuple[Store, Artifact, bool]] = []
    planned: dict[str, int] = {}
    for src in stores:
        for artifact in src.list():  # oldest first: inputs before the artifacts built from them
            if only is not None and artifact.id not in only:
                continue
            theirs = artifact.manifest.get("content_hash")
            if artifact.id in planned:
                i = planned[artifact.id]
                first = plan[i][1]
                same = theirs == first.manifest.get("content_hash")
                if same and pruned_files(first.path) and not pruned_files(artifact.path):
                    plan[i] = (src, artifact, plan[i][2])
                else:
                    (report.same if same else report.differs).append(artifact.id)
                continue
            fill = False
            if into.exists(artifact.id):
                ours = into.open(artifact.id).manifest.get("content_hash")
                fill = theirs == ours and bool(pruned_files(into.path_for(artifact.id))) and not pruned_files(
                    artifact.path)
                if not fill:
                    (report.same if theirs == ours else report.differs).append(artifact.id)
                    continue
            planned[artifact.id] = len(plan)
            plan.append((src, artifact, fill))
    return plan


def _check_incoming(into: Store, plan: list[tuple[Store, Artifact, bool]], allow_missing_inputs: bool) -> None:
    """Verify every planned artifact (hashes, id, containment, lineage) before the first is copied."""
    from hcrmp_data.store.verify import check_artifact

    incoming = {artifact.id: artifact.path for _, artifact, _ in plan}
    for src, artifact, _ in plan:

        def find(input_id: str, src: Store = src) -> Path | None:
            for store in (src, into):
                if store.exists(input_id):
                    return store.path_for(input_id)
            return incoming.get(input_id)  # arriving from another source in this merge

        check = check_artifact(artifact.path, find, allow_missing_inputs=allow_missing_inputs)
        if check.problems:
            first = check.problems[0]
            more = f" (and {len(check.problems) - 1} more problem(s))" if len(check.problems) > 1 else ""
            raise HcrmpError(
                f"merge: {check.id} from {src.home} fails verification: {first.file + ': ' if first.file else ''}"
                f"{first.message}{more}; nothing was copied, {into.home} is unchanged (rebuild it in its home, "
                f"or see `hcrmp-data --home {src.home} verify {artifact.path}`)"
            )


def _copy_in(into: Store, path: Path, artifact_id: str) -> None:
    into.tmp_root.mkdir(parents=True, exist_ok=True)
    work = into.tmp_root / f".merge-{artifact_id}"
    if work.exists():  # a killed merge's leftover
        _make_writable(work)
        shutil.rmtree(work)
    shutil.copytree(path, work)
    _make_writable(work)  # the copy keeps the source's read-only modes; moving a folder needs write on it
    final = into.path_for(artifact_id)
    final.parent.mkdir(parents=True, exist_ok=True)
    old = into.tmp_root / f".merge-old-{artifact_id}"
    if final.exists():  # a pruned copy being filled in: set it aside, never delete before the rename
        shutil.rmtree(old, ignore_errors=True)
        os.rename(final, old)
    os.rename(work, final)
    fsync_dir(final.parent)
    _make_read_only(final)
    shutil.rmtree(old, ignore_errors=True)


def _make_writable(root: Path) -> None:
    for folder, _, files in os.walk(root):
        os.chmod(folder, 0o755)
        for name in files:
            os.chmod(os.path.join(folder, name), 0o644)
