"""The artifact store: ``home/artifacts/<kind>/<id>/``, built atomically, read by id or path.

A build runs in ``home/artifacts/.tmp/<id>/`` under an exclusive lock (``.tmp/<id>.lock``, released by
the kernel if the process dies) and is renamed into place after its manifest is written. So an
artifact directory is either complete or absent; a killed build leaves only its temp directory, which
the next build of the same id resumes (or ``hcrmp-data gc`` removes).
"""

from __future__ import annotations

import fcntl
import os
import shutil
import stat
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hcrmp_data.errors import HcrmpError
from hcrmp_data.paths import ARTIFACTS_DIR, resolve_home
from hcrmp_data.store.artifact import MANIFEST_NAME, Artifact, looks_like_id, read_manifest
from hcrmp_data.store.ids import ArtifactSpec, is_artifact_id, kind_of
from hcrmp_data.store.writer import ArtifactWriter, fsync_dir

TMP_DIR = ".tmp"  # under home/artifacts: unfinished builds and their locks
LOCK_SUFFIX = ".lock"

BuildFn = Callable[[ArtifactWriter], Any]


@dataclass(frozen=True)
class TempDir:
    """An unfinished build left in ``.tmp``: resumable by rerunning its stage, or removable by gc."""

    id: str
    path: Path
    busy: bool  # a live process holds its lock right now
    nbytes: int


def _dir_size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


@contextmanager
def exclusive(lock_path: Path, artifact_id: str) -> Iterator[None]:
    """Hold the build lock of one id, or fail saying which process has it."""
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            raise HcrmpError(
                f"artifact {artifact_id} is being built by another process (pid {holder}); "
                "wait for it to finish, then rerun (the rerun will be a no-op)"
            ) from exc
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode("ascii"), 0)
        yield
    finally:
        os.close(fd)


def is_locked(lock_path: Path) -> bool:
    """True when a live process holds this build lock."""
    try:
        fd = os.open(lock_path, os.O_RDWR)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def _make_read_only(root: Path) -> None:
    """Artifacts are immutable: drop write permission on their files (directories stay removable)."""
    for path in root.rglob("*"):
        if path.is_file():
            mode = path.stat().st_mode
            path.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


class Store:
    """Artifacts under one output root. Cheap to construct; touches the disk only when asked."""

    def __init__(self, home: str | os.PathLike[str] | None = None) -> None:
        self.home = resolve_home(home)
        self.root = self.home / ARTIFACTS_DIR
        self.tmp_root = self.root / TMP_DIR

    def __repr__(self) -> str:
        return f"Store({str(self.home)!r})"

    # -- finding ---------------------------------------------------------------------------------

    def path_for(self, artifact_id: str) -> Path:
        """Where the artifact with this id lives (whether or not it exists)."""
        return self.root / kind_of(artifact_id) / artifact_id

    def exists(self, artifact_id: str) -> bool:
        """True when the artifact is complete (its manifest is in place)."""
        return is_artifact_id(artifact_id) and (self.path_for(artifact_id) / MANIFEST_NAME).is_file()

    def resolve(self, id_or_prefix: str) -> str:
        """Full id for an id or a unique prefix of one (``kb-3fa2``); errors list the candidates."""
        if self.exists(id_or_prefix):
            return id_or_prefix
        kind, _, _ = id_or_prefix.rpartition("-")
        candidates = [a.id for a in self.list(kind or None) if a.id.startswith(id_or_prefix)]
        if len(candidates) == 1:
            return candidates[0]
        if candidates:
            raise HcrmpError(
                f"{id_or_prefix!r} matches {len(candidates)} artifacts ({', '.join(candidates[:5])}); "
                "give more of the id"
            )
        raise HcrmpError(
            f"no artifact {id_or_prefix!r} under {self.root}; list them with `hcrmp-data ls` "
            "(or pass the --home it was built in)"
        )

    def open(self, id_or_path: str | os.PathLike[str]) -> Artifact:
        """The finished artifact with this id (or unique id prefix), or at this directory."""
        text = os.fspath(id_or_path)
        if isinstance(id_or_path, str) and looks_like_id(text) and not Path(text).is_dir():
            path = self.path_for(self.resolve(text))
        else:
            path = Path(text).expanduser().resolve()
            if not path.is_dir():
                raise HcrmpError(
                    f"{text}: no such artifact id or directory; list artifacts with `hcrmp-data ls`"
                )
        return Artifact(path, read_manifest(path))

    def list(self, kind: str | None = None) -> list[Artifact]:
        """Finished artifacts, oldest first (then by id), optionally of one kind."""
        if not self.root.is_dir():
            return []
        kinds = [kind] if kind else sorted(p.name for p in self.root.iterdir() if not p.name.startswith("."))
        found = []
        for k in kinds:
            folder = self.root / k
            if not folder.is_dir():
                continue
            for path in folder.iterdir():
                if path.is_dir() and is_artifact_id(path.name) and (path / MANIFEST_NAME).is_file():
                    found.append(Artifact(path, read_manifest(path)))
        found.sort(key=lambda a: (a.created or "", a.id))
        return found

    def latest(self, kind: str) -> Artifact | None:
        """The most recently created artifact of ``kind``, or None."""
        artifacts = self.list(kind)
        return artifacts[-1] if artifacts else None

    def lineage(self, artifact: Artifact | str) -> dict[str, Any]:
        """The tree of what an artifact was built from: ``{"artifact", "present", "kind", "created",
        "inputs": [...]}``; inputs missing from this store are leaves with ``present: False``."""
        if isinstance(artifact, str):
            if not self.exists(artifact):
                return {"artifact": artifact, "present": False, "kind": None, "created": None, "inputs": []}
            artifact = self.open(artifact)
        return {
            "artifact": artifact.id,
            "present": True,
            "kind": artifact.kind,
            "created": artifact.created,
            "inputs": [self.lineage(i) for i in artifact.inputs],
        }

    def kinds(self) -> list[str]:
        """Kinds with at least one finished artifact."""
        return sorted({a.kind for a in self.list()})

    def temp_dirs(self) -> list[TempDir]:
        """Unfinished builds in ``.tmp`` (busy ones are being written by a live process)."""
        if not self.tmp_root.is_dir():
            return []
        found = []
        for path in sorted(self.tmp_root.iterdir()):
            if path.is_dir():
                busy = is_locked(self.tmp_root / f"{path.name}{LOCK_SUFFIX}")
                found.append(TempDir(path.name, path, busy, _dir_size(path)))
        return found

    # -- writing ---------------------------------------------------------------------------------

    def build(self, spec: ArtifactSpec, build_fn: BuildFn, *, resume: bool = True) -> tuple[Artifact, bool]:
        """Build ``spec`` with ``build_fn(writer)`` unless it exists; returns ``(artifact, created)``.

        ``created`` is False when the id was already complete: nothing ran, nothing changed (say so).
        If ``build_fn`` raises or the process dies, the temp directory stays and the next call with
        the same spec resumes in it (``resume=False`` starts from an empty directory instead).
        """
        artifact_id = spec.id
        final = self.path_for(artifact_id)
        if self.exists(artifact_id):
            return self.open(artifact_id), False
        if final.exists():
            raise HcrmpError(
                f"{final}: directory exists without a complete {MANIFEST_NAME} (not written by the "
                "store); remove it and rerun"
            )
        input_hashes = {}
        for input_id in spec.inputs:
            if not self.exists(input_id):
                raise HcrmpError(
                    f"{artifact_id}: input {input_id} is not in {self.root}; build it first, or pass the "
                    "--home it lives in"
                )
            input_hashes[input_id] = self.open(input_id).manifest.get("content_hash")
        self.tmp_root.mkdir(parents=True, exist_ok=True)
        lock_path = self.tmp_root / f"{artifact_id}{LOCK_SUFFIX}"
        with exclusive(lock_path, artifact_id):
            if self.exists(artifact_id):  # another process finished it while we waited
                return self.open(artifact_id), False
            work = self.tmp_root / artifact_id
            if work.exists() and not resume:
                shutil.rmtree(work)
            work.mkdir(exist_ok=True)
            writer = ArtifactWriter(spec, work)
            build_fn(writer)
            manifest = writer.finalize(input_hashes)
            final.parent.mkdir(parents=True, exist_ok=True)
            os.rename(work, final)
            fsync_dir(final.parent)
            _make_read_only(final)
            lock_path.unlink(missing_ok=True)
        return Artifact(final, manifest), True

    def remove(self, artifact_id: str) -> int:
        """Delete one artifact (gc's job; artifacts are otherwise immutable); returns bytes freed."""
        path = self.path_for(artifact_id)
        if not path.is_dir():
            return 0
        size = _dir_size(path)
        trash = self.tmp_root / f".trash-{artifact_id}"
        self.tmp_root.mkdir(parents=True, exist_ok=True)
        os.rename(path, trash)  # vanishes atomically, then is deleted at leisure
        shutil.rmtree(trash)
        return size


def open_artifact(id_or_path: str | os.PathLike[str], home: str | os.PathLike[str] | None = None) -> Artifact:
    """Open a finished artifact by id, unique id prefix or directory (``home`` defaults as the CLI's)."""
    return Store(home).open(id_or_path)
