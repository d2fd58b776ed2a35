"""Pruned artifacts: a copy that leaves out files a reader of it does not need, and says so.

Shipping reference checkpoints is the case: evaluating a policy needs its weights, not the
optimizer state kept for resuming training (two thirds of a checkpoint's bytes), and the report
needs an evaluation's episodes and metrics, not its per-step log (nearly all of its bytes). Reading
a pruned table raises an error that says so. A pruned artifact
keeps its manifest untouched (same id, same content hash, so locks and lineage still hold) and gains
``pruned.json``, ``{"files": {relpath: reason}}``. ``verify`` and ``merge`` accept a listed file's
absence (a warning that names the reason); every file that is there is still checked, and a merge
from a store holding the full artifact fills the pruned one in.
"""

from __future__ import annotations

import json
from pathlib import Path

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store.artifact import PRUNED_NAME, pruned_files, read_manifest


def prune(path: str | Path, files: dict[str, str]) -> list[str]:
    """Delete ``files`` (``{relpath: reason}``) from the finished artifact at ``path``; returns those removed.

    ``pruned.json`` is written (atomically) before any file goes, so an interrupted prune leaves an
    artifact that still verifies. Names that are not manifest files are an error: nothing is removed.
    """
    path = Path(path)
    recorded = {entry["path"] for entry in read_manifest(path).get("files") or []}
    unknown = sorted(set(files) - recorded)
    if unknown:
        raise HcrmpError(f"prune: {path} has no file {unknown[0]!r} in its manifest; nothing was removed")
    listed = {**pruned_files(path), **files}
    tmp = path.parent / f".{path.name}.{PRUNED_NAME}.tmp"  # outside the artifact: a kill leaves no stray file in it
    tmp.write_text(json.dumps({"files": dict(sorted(listed.items()))}, indent=2) + "\n", encoding="utf-8")
    tmp.chmod(0o444)
    tmp.rename(path / PRUNED_NAME)
    removed = []
    for rel in sorted(files):
        target = path / rel
        if target.is_file():
            target.unlink()
            removed.append(rel)
    return removed
