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
from hcrmp_data.store.artifact import PRUNED_NAME, entry_path, pruned_files, read_manifest


def prune(path: str | Path, files: dict[str, str]) -> list[str]:
    """Delete ``files`` (``{relpath: reason}``) from the finished artifact at ``path``; returns those removed.

    ``pruned.json`` is written (atomically) before any file goes, so an interrupted prune leaves an
    artifact that still verifies. Names that are not manifest files, or entries (here or in an existing
    ``pruned.json``) that lead out of the artifact folder, are an error: nothing is removed.
    """
    path = Path(path)
    manifest = read_manifest(path)
    recorded = {entry.get("path") for entry in manifest.get("files") or []}
    unknown = sorted(set(files) - recorded)
    if unknown:
        raise HcrmpError(f"prune: {path} has no file {unknown[0]!r} in its manifest; nothing was removed")
    try:
        targets = [entry_path(path, rel, str(manifest["id"])) for rel in sorted(files)]
        listed = {**pruned_files(path), **files}
    except HcrmpError as exc:
        raise HcrmpError(f"prune: {exc}; nothing was removed") from exc
    tmp = path.parent / f".{path.name}.{PRUNED_NAME}.tmp"  # outside the artifact: a kill leaves no stray file in it
    tmp.unlink(missing_ok=True)  # a leftover (or a planted link) is replaced, never written through
    tmp.write_text(json.dumps({"files": dict(sorted(listed.items()))}, indent=2) + "\n", encoding="utf-8")
    tmp.chmod(0o444)
    tmp.rename(path / PRUNED_NAME)
    removed = []
    for rel, target in zip(sorted(files), targets, strict=True):
        if target.is_file():
            target.unlink()
            removed.append(rel)
    return removed
