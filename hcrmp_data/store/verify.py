"""Rechecking artifacts: content hashes, ids, lineage, and agreement with a lock file.

``verify`` trusts nothing it can recompute: every file is rehashed, the id is recomputed from the
manifest's identity fields, the content hash from the file hashes, and each input must be present
with the content hash it had when the artifact was built. A lock file (written by
``verify --write-lock``) pins ids and content hashes; comparing to it applies the determinism policy:
``exact`` artifacts must match anywhere, ``platform`` artifacts only where the platform key matches.
Artifacts that carry evaluation metrics (eval artifacts: summary ``metrics`` rows with confidence
bounds) are also pinned by those numbers: built on another platform, they are compared by metric,
each value within the locked run's own confidence interval (``metric-match`` / ``metric-mismatch``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import hashing
from hcrmp_data.store import platform as _platform
from hcrmp_data.store.artifact import (
    MANIFEST_NAME,
    PRUNED_NAME,
    entry_problem,
    looks_like_id,
    pruned_files,
    read_manifest,
)
from hcrmp_data.store.ids import id_from_manifest, is_artifact_id
from hcrmp_data.store.store import TMP_DIR, Store

LOCK_VERSION = 1
LOCK_STATUSES = ("match", "metric-match", "platform-differs", "metric-mismatch", "mismatch", "missing", "unlocked")
LOCKED_METRICS = ("SR", "CR", "AS", "TD", "TS", "SV", "AV")  # the paper's seven, with their _lo/_hi bounds


@dataclass
class Problem:
    """One failed check; ``file`` is the artifact-relative file it concerns, or None."""

    file: str | None
    message: str

    def to_dict(self) -> dict[str, Any]:
        return {"file": self.file, "problem": self.message}


@dataclass
class ArtifactCheck:
    """The result of verifying one artifact directory."""

    id: str
    path: Path
    kind: str | None = None
    determinism: str | None = None
    platform_key: str | None = None
    platform: dict[str, Any] = field(default_factory=dict)  # the keyed fingerprint it was built on
    content_hash: str | None = None
    files: dict[str, str] = field(default_factory=dict)  # recorded relpath -> hash
    problems: list[Problem] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    lock: str | None = None  # one of LOCK_STATUSES when compared to a lock
    lock_detail: str | None = None

    @property
    def ok(self) -> bool:
        return not self.problems and self.lock not in ("mismatch", "metric-mismatch", "missing")

    def to_dict(self) -> dict[str, Any]:
        return {
            "artifact": self.id,
            "kind": self.kind,
            "path": str(self.path),
            "ok": self.ok,
            "determinism": self.determinism,
            "platform_key": self.platform_key,
            "content_hash": self.content_hash,
            "problems": [p.to_dict() for p in self.problems],
            "warnings": list(self.warnings),
            "lock": self.lock,
            "lock_detail": self.lock_detail,
        }


@dataclass
class VerifyReport:
    """Everything ``hcrmp-data verify`` found; ``ok`` decides the exit status."""

    target: str
    checks: list[ArtifactCheck]
    lock_path: str | None = None
    missing: list[str] = field(default_factory=list)  # ids in the lock that were not found
    strict_platform: bool = False

    @property
    def ok(self) -> bool:
        if self.missing or not all(c.ok for c in self.checks):
            return False
        return not (
            self.strict_platform and any(c.lock in ("platform-differs", "metric-match") for c in self.checks)
        )

    def failures(self) -> list[str]:
        """One line per failure: ``ID: FILE: problem``."""
        lines = []
        for check in self.checks:
            for p in check.problems:
                lines.append(f"{check.id}: {p.file + ': ' if p.file else ''}{p.message}")
            if check.lock in ("mismatch", "metric-mismatch") or (
                self.strict_platform and check.lock in ("platform-differs", "metric-match")
            ):
                lines.append(f"{check.id}: {check.lock_detail}")
        lines.extend(f"{i}: in lock {self.lock_path} but not found" for i in self.missing)
        return lines

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {
            "ok": self.ok,
            "target": self.target,
            "platform_key": _platform.platform_key(),
            "checked": len(self.checks),
            "artifacts": [c.to_dict() for c in self.checks],
            "failures": self.failures(),
        }
        if self.lock_path is not None:
            groups: dict[str, Any] = {
                "match": {"exact": [], "platform": []},
                "metric_match": [],
                "platform_differs": [],
                "metric_mismatch": [],
                "mismatch": [],
                "unlocked": [],
            }
            for c in self.checks:
                if c.lock == "match":
                    groups["match"]["exact" if c.determinism == "exact" else "platform"].append(c.id)
                elif c.lock in ("metric-match", "platform-differs", "metric-mismatch", "mismatch", "unlocked"):
                    groups[c.lock.replace("-", "_")].append(c.id)
            groups["missing"] = list(self.missing)
            doc["lock"] = {"path": self.lock_path, **groups}
        return doc


def check_artifact(
    path: Path,
    find_input: Callable[[str], Path | None],
    *,
    allow_missing_inputs: bool = False,
) -> ArtifactCheck:
    """Verify one artifact directory; ``find_input`` maps an input id to its directory or None."""
    path = Path(path)
    check = ArtifactCheck(id=path.name, path=path)
    if path.is_symlink():
        check.problems.append(Problem(None, f"the artifact folder is a symbolic link (to {os.readlink(path)}); "
                                            "an artifact is a plain folder of plain files"))
        return check
    try:
        manifest = read_manifest(path)
    except HcrmpError as exc:
        check.problems.append(Problem(MANIFEST_NAME, str(exc)))
        return check
    check.id = str(manifest["id"])
    check.kind = str(manifest["kind"])
    check.determinism = str(manifest.get("determinism", "platform"))
    built_on = manifest.get("platform") or {}
    check.platform_key = built_on.get("key")
    check.platform = {k: built_on.get(k) for k in _platform.KEYED_FIELDS if k in built_on}
    check.content_hash = manifest.get("content_hash")
    policy = manifest.get("policy") or {}
    if check.determinism == "platform" and policy.get("threads_pinned") is False:
        check.warnings.append(
            "built without pinned threads (hcrmp_data.seeding.pin_threads): its bytes may not reproduce "
            "even on a matching platform"
        )
    if policy.get("libsumo_in_parent"):
        check.warnings.append(
            "built in a process that imported libsumo (the policy runs SUMO in spawned workers)"
        )
    try:
        expected_id = id_from_manifest(manifest)
    except (HcrmpError, KeyError, TypeError) as exc:
        check.problems.append(Problem(MANIFEST_NAME, f"identity fields are invalid ({exc})"))
    else:
        if expected_id != check.id:
            check.problems.append(
                Problem(
                    MANIFEST_NAME,
                    f"id {check.id} does not match its config/inputs (they hash to {expected_id})",
                )
            )
    if path.name != check.id:
        check.problems.append(Problem(None, f"directory name {path.name!r} is not the artifact id"))

    try:
        pruned = pruned_files(path)
    except HcrmpError as exc:
        check.problems.append(Problem(PRUNED_NAME, str(exc)))
        pruned = {}
    recorded: dict[str, str] = {}
    for entry in manifest.get("files") or []:
        rel, want = entry.get("path"), entry.get("hash")
        if not isinstance(rel, str) or not isinstance(want, str):
            check.problems.append(Problem(MANIFEST_NAME, f"malformed file entry {entry!r}"))
            continue
        recorded[rel] = want
        unsafe = entry_problem(path, rel)
        if unsafe is not None:
            check.problems.append(Problem(rel, f"manifest entry {unsafe}: not followed (entries must be relative "
                                               "paths inside the artifact folder)"))
            continue
        file = path / rel
        if not file.is_file():
            if rel in pruned:
                check.warnings.append(f"{rel}: pruned ({pruned[rel]})")
            else:
                check.problems.append(Problem(rel, "file is missing"))
            continue
        try:
            if want.startswith(hashing.LOGICAL_SCHEME + ":"):
                got, rows = hashing.parquet_hash(file)
                if "rows" in entry and rows != entry["rows"]:
                    check.problems.append(Problem(rel, f"has {rows} rows, the manifest says {entry['rows']}"))
            else:
                got = hashing.file_hash(file)
        except Exception as exc:  # a corrupt Parquet file raises pyarrow's own errors
            reason = " ".join(str(exc).split())  # one line: failures end up in a one-line error
            check.problems.append(Problem(rel, f"cannot be read ({type(exc).__name__}: {reason})"))
            continue
        if got != want:
            check.problems.append(Problem(rel, f"content hash differs from the manifest ({got} != {want})"))
    check.files = recorded
    for file in sorted(path.rglob("*")):  # rglob lists symbolic links but never descends into them
        rel = file.relative_to(path).as_posix()
        if file.is_symlink():
            check.problems.append(Problem(rel, f"is a symbolic link (to {os.readlink(file)}); an artifact holds "
                                               "plain files only, and verify follows no link"))
        elif file.is_file() and rel not in (MANIFEST_NAME, PRUNED_NAME) and rel not in recorded:
            check.problems.append(Problem(rel, "file is not in the manifest"))
    if recorded and hashing.combine_hashes(recorded) != check.content_hash:
        check.problems.append(Problem(MANIFEST_NAME, "content_hash does not match the file hashes"))

    input_hashes = manifest.get("input_hashes") or {}
    for input_id in manifest.get("inputs") or []:
        input_path = find_input(input_id)
        if input_path is None:
            message = f"input {input_id} is not present, so lineage cannot be checked"
            if allow_missing_inputs:
                check.warnings.append(message)
            else:
                check.problems.append(
                    Problem(None, message + " (rebuild it, or pass --allow-missing-inputs)")
                )
            continue
        try:
            found = read_manifest(input_path).get("content_hash")
        except HcrmpError as exc:
            check.problems.append(Problem(None, f"input {input_id}: {exc}"))
            continue
        want = input_hashes.get(input_id)
        if want is not None and found != want:
            check.problems.append(
                Problem(None, f"input {input_id} changed since this artifact was built ({found} != {want})")
            )
    return check


def _scan(root: Path) -> list[Path]:
    """Artifact directories under ``root`` (any depth), skipping the store's temp area.

    A link to a folder holding a manifest counts too (``Store.list`` sees one), so verify fails it
    rather than passing over it: rglob never descends into links.
    """
    found = set()
    for path in root.rglob("*"):
        rel = path.relative_to(root).parts
        if TMP_DIR in rel or any(p.startswith(".") for p in rel):
            continue
        if path.name == MANIFEST_NAME:
            found.add(path.parent)
        elif path.is_symlink() and (path / MANIFEST_NAME).is_file():
            found.add(path)
    return sorted(found)


def _closure(start: Iterable[Path], find_input: Callable[[str], Path | None]) -> list[Path]:
    """The given artifacts and, transitively, the inputs they were built from."""
    seen: dict[Path, None] = {}
    stack = list(start)
    while stack:
        path = stack.pop(0)
        if path in seen:
            continue
        seen[path] = None
        try:
            inputs = read_manifest(path).get("inputs") or []
        except HcrmpError:
            continue
        for input_id in inputs:
            input_path = find_input(input_id)
            if input_path is not None:
                stack.append(input_path)
    return list(seen)


def resolve_target(target: str | None, store: Store) -> tuple[list[Path], dict[str, Path]]:
    """Artifact directories to check, and an id index for resolving their inputs."""
    index: dict[str, Path] = {}
    if target is None:
        paths = _scan(store.root) if store.root.is_dir() else []
    elif looks_like_id(target) and not Path(target).exists():
        paths = [store.open(target).path]
    else:
        root = Path(target).expanduser().resolve()
        if not root.is_dir():
            raise HcrmpError(f"verify: {target} is neither an artifact id nor a directory")
        paths = [root] if (root / MANIFEST_NAME).is_file() else _scan(root)
        if not paths and not (root / MANIFEST_NAME).exists():
            raise HcrmpError(f"verify: no artifacts (no {MANIFEST_NAME}) under {root}")
    for p in paths:
        if is_artifact_id(p.name):
            index[p.name] = p
    return paths, index


def verify(
    target: str | None,
    store: Store,
    *,
    lock: str | Path | None = None,
    allow_missing_inputs: bool = False,
    strict_platform: bool = False,
) -> VerifyReport:
    """Verify one artifact (with its lineage), everything under a directory, or the whole store."""
    paths, index = resolve_target(target, store)

    def find_input(input_id: str) -> Path | None:
        if input_id in index:
            return index[input_id]
        return store.path_for(input_id) if store.exists(input_id) else None

    if target is not None:
        paths = _closure(paths, find_input)
    checks = [check_artifact(p, find_input, allow_missing_inputs=allow_missing_inputs) for p in paths]
    report = VerifyReport(
        target=str(target) if target is not None else str(store.root),
        checks=checks,
        strict_platform=strict_platform,
    )
    if lock is not None:
        compare_to_lock(report, read_lock(Path(lock)), str(lock))
    return report


def lock_document(report: VerifyReport) -> dict[str, Any]:
    """The lock file for the artifacts of a passing report: ids, content and file hashes, platforms."""
    if not report.ok:
        raise HcrmpError(
            "verify: not writing a lock file while artifacts fail verification: " + report.failures()[0]
        )
    artifacts = {}
    for c in sorted(report.checks, key=lambda c: c.id):
        artifacts[c.id] = {
            "kind": c.kind,
            "determinism": c.determinism,
            "content_hash": c.content_hash,
            "platform_key": c.platform_key,
            "platform": c.platform,
            "files": dict(sorted(c.files.items())),
        }
        metrics = _metrics(c.path)
        if metrics:
            artifacts[c.id]["metrics"] = metrics
    return {"lock_version": LOCK_VERSION, "platform": _platform.fingerprint(), "artifacts": artifacts}


def _metrics(path: Path) -> dict[str, dict[str, list[float]]]:
    """``{method: {metric: [value, lo, hi]}}`` of an artifact whose summary has metrics rows, else {}."""
    rows = (read_manifest(path).get("summary") or {}).get("metrics")
    if not isinstance(rows, list):
        return {}
    out: dict[str, dict[str, list[float]]] = {}
    for row in rows:
        if isinstance(row, dict) and "method" in row:
            out[str(row["method"])] = {m: [row[m], row[f"{m}_lo"], row[f"{m}_hi"]] for m in LOCKED_METRICS
                                       if all(isinstance(row.get(k), (int, float)) for k in (m, f"{m}_lo", f"{m}_hi"))}
    return out


def _compare_metrics(locked: dict[str, Any], path: Path) -> list[str]:
    """What falls outside the locked confidence intervals ([] when every locked value is within)."""
    now = _metrics(path)
    out = []
    for method, values in sorted(locked.items()):
        for metric, (_, lo, hi) in sorted(values.items()):
            got = now.get(method, {}).get(metric)
            if got is None:
                out.append(f"{method} {metric} missing")
            elif not lo - 1e-9 <= got[0] <= hi + 1e-9:
                out.append(f"{method} {metric} {got[0]:.4g} outside the locked CI [{lo:.4g}, {hi:.4g}]")
    return out


def write_lock(report: VerifyReport, path: Path) -> Path:
    """Write ``lock_document(report)`` as JSON (sorted, stable: fit for version control)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(lock_document(report), indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return path


def read_lock(path: Path) -> dict[str, Any]:
    """Load a lock file; errors name the file and say how to make one."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise HcrmpError(
            f"--lock {path}: no such file; write one with `hcrmp-data verify --write-lock FILE`"
        ) from exc
    except json.JSONDecodeError as exc:
        raise HcrmpError(f"--lock {path}: not valid JSON ({exc})") from exc
    if not isinstance(doc, dict) or not isinstance(doc.get("artifacts"), dict):
        raise HcrmpError(f"--lock {path}: not an hcrmp-data lock file (no 'artifacts' table)")
    if doc.get("lock_version", 0) > LOCK_VERSION:
        raise HcrmpError(
            f"--lock {path}: lock version {doc['lock_version']} is newer than this hcrmp-data reads"
        )
    return doc


def compare_to_lock(report: VerifyReport, lock: dict[str, Any], lock_path: str) -> None:
    """Fill in each check's lock status per the determinism policy (see module docstring)."""
    report.lock_path = lock_path
    pinned: dict[str, Any] = lock["artifacts"]
    found = {c.id for c in report.checks}
    report.missing = sorted(set(pinned) - found)
    for check in report.checks:
        entry = pinned.get(check.id)
        if entry is None:
            check.lock, check.lock_detail = "unlocked", "not in the lock file"
            continue
        if entry.get("content_hash") == check.content_hash:
            check.lock = "match"
            check.lock_detail = "identical content" + (
                " (bit-exact on any platform)"
                if check.determinism == "exact"
                else " (platform-dependent stage)"
            )
            continue
        changed = sorted(
            f
            for f in set(entry.get("files") or {}) | set(check.files)
            if (entry.get("files") or {}).get(f) != check.files.get(f)
        )
        which = f"file {changed[0]}" if changed else "content hash"
        if check.determinism == "platform" and entry.get("platform_key") != check.platform_key:
            difference = _platform.describe_difference(entry.get("platform") or {}, check.platform)
            check.lock = "platform-differs"
            check.lock_detail = (
                f"{which} differs from the lock, as allowed for a platform-dependent stage built on another "
                f"platform ({difference})"
            )
            if entry.get("metrics"):
                outside = _compare_metrics(entry["metrics"], check.path)
                check.lock = "metric-mismatch" if outside else "metric-match"
                check.lock_detail = (
                    f"built on another platform ({difference}); its metrics, compared with the lock's: "
                    + ("; ".join(outside[:3]) if outside else "every one within the locked confidence interval")
                )
        else:
            check.lock = "mismatch"
            reason = "an exact stage" if check.determinism == "exact" else "same platform key"
            check.lock_detail = f"{which} differs from the lock ({reason}: it should be identical)"
