"""Reading a finished artifact: its manifest, tables (pyarrow / DuckDB) and files.

An artifact directory counts as finished only when its ``manifest.json`` is complete: the manifest is
the last file written, and the directory is renamed into place after it, so a reader never sees a
half-written artifact.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store.ids import is_artifact_id

if TYPE_CHECKING:
    import duckdb
    import pyarrow as pa
    import pyarrow.dataset as ds

MANIFEST_NAME = "manifest.json"
PRUNED_NAME = "pruned.json"  # files a shipped copy leaves out, and why (hcrmp_data.store.prune)
MANIFEST_VERSION = 1
REQUIRED_FIELDS = ("manifest_version", "id", "kind", "format_version", "impl_version", "config", "inputs")
STORE_FILES = (MANIFEST_NAME, PRUNED_NAME)  # written by the store, never listed as artifact files


def _refuse_link(file: Path) -> None:
    """The store's own files are read only as plain files: a link could point anywhere."""
    if file.is_symlink():
        raise HcrmpError(f"{file}: is a symbolic link; the store reads its own files only as plain files")


def read_manifest(path: Path) -> dict[str, Any]:
    """Load and sanity-check ``path/manifest.json``; HcrmpError says what is wrong and where."""
    file = Path(path) / MANIFEST_NAME
    _refuse_link(file)
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise HcrmpError(
            f"{path}: not a finished artifact (no {MANIFEST_NAME}); an unfinished build lives under "
            "artifacts/.tmp and is resumed by rerunning its command or removed by `hcrmp-data gc`"
        ) from exc
    try:
        manifest = json.loads(text)
    except json.JSONDecodeError as exc:
        raise HcrmpError(f"{file}: manifest is not valid JSON ({exc}); run `hcrmp-data verify`") from exc
    if not isinstance(manifest, dict):
        raise HcrmpError(f"{file}: manifest is not a JSON object")
    missing = [k for k in REQUIRED_FIELDS if k not in manifest]
    if missing:
        raise HcrmpError(f"{file}: manifest misses field {missing[0]!r}; the artifact is damaged")
    if manifest["manifest_version"] > MANIFEST_VERSION:
        raise HcrmpError(
            f"{file}: manifest version {manifest['manifest_version']} is newer than this hcrmp-data "
            f"reads ({MANIFEST_VERSION}); upgrade hcrmp-data"
        )
    return manifest


def entry_problem(root: Path, rel: object) -> str | None:
    """Why the manifest or pruned.json entry ``rel`` does not name a file inside ``root``, or None.

    Manifests travel (``merge``, the shipped ``checkpoints/``), so an entry is a claim to check before
    it becomes a path: no reader, ``verify`` or ``prune`` may follow one out of the artifact folder.
    """
    if not isinstance(rel, str) or not rel:
        return "is not a non-empty string"
    if rel.startswith("/"):
        return "is an absolute path"
    parts = rel.split("/")
    if ".." in parts:
        return "has a '..' component"
    if "\x00" in rel or any(p in ("", ".") for p in parts):
        return "is not a plain relative path (empty or '.' parts, or a NUL byte)"
    if rel in STORE_FILES:
        return "names a file the store itself writes"
    root = Path(root)
    path = root
    for part in parts:
        path = path / part
        if path.is_symlink():
            return f"goes through the symbolic link {path.relative_to(root).as_posix()!r}"
    # The checks above name the usual ways out; this is the rule itself.
    if not path.resolve().is_relative_to(root.resolve()):
        return "resolves outside the artifact folder"
    return None


def entry_path(root: Path, rel: str, artifact_id: str, source: str = MANIFEST_NAME) -> Path:
    """``root / rel`` for an entry of ``source`` that stays inside the artifact folder ``root``.

    Raises:
        HcrmpError: naming the artifact and the entry, when it would leave the folder.
    """
    problem = entry_problem(root, rel)
    if problem is not None:
        raise HcrmpError(
            f"artifact {artifact_id}: {source} entry {rel!r} {problem}; refusing to follow it (entries must be "
            "relative paths inside the artifact folder): the artifact is damaged or not written by hcrmp-data, "
            "so remove it or rebuild it in its home"
        )
    return Path(root) / rel


def pruned_files(path: str | Path) -> dict[str, str]:
    """``{relpath: reason}`` of the files left out of the artifact at ``path`` (empty when it is whole)."""
    file = Path(path) / PRUNED_NAME
    _refuse_link(file)
    if not file.is_file():
        return {}
    try:
        doc = json.loads(file.read_text(encoding="utf-8"))
        files = doc["files"]
        if not isinstance(files, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in files.items()):
            raise TypeError("files is not an object of strings")
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise HcrmpError(f"{file}: malformed ({exc}); it must be {{\"files\": {{relpath: reason}}}}") from exc
    for rel in files:
        entry_path(Path(path), rel, Path(path).name, PRUNED_NAME)
    return dict(files)


class Artifact:
    """A finished, immutable artifact on disk. Cheap to create; the manifest is read once."""

    def __init__(self, path: Path, manifest: Mapping[str, Any] | None = None) -> None:
        self.path = Path(path)
        if manifest is not None:
            self.__dict__["manifest"] = dict(manifest)

    def __repr__(self) -> str:
        return f"Artifact({self.id!r}, path={str(self.path)!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Artifact) and (self.id, self.path) == (other.id, other.path)

    def __hash__(self) -> int:
        return hash((self.id, self.path))

    @cached_property
    def manifest(self) -> dict[str, Any]:
        """The parsed ``manifest.json`` (treat as read-only)."""
        return read_manifest(self.path)

    @property
    def id(self) -> str:
        return str(self.manifest["id"])

    @property
    def kind(self) -> str:
        return str(self.manifest["kind"])

    @property
    def format_version(self) -> int:
        return int(self.manifest["format_version"])

    @property
    def impl_version(self) -> int:
        return int(self.manifest["impl_version"])

    @property
    def config(self) -> dict[str, Any]:
        """The resolved config the artifact was built from."""
        return dict(self.manifest["config"])

    @property
    def inputs(self) -> tuple[str, ...]:
        """Ids of the artifacts this one was computed from."""
        return tuple(self.manifest["inputs"])

    @property
    def summary(self) -> dict[str, Any]:
        """Stage-specific figures recorded with ``writer.set_summary`` (metrics, counts)."""
        return dict(self.manifest.get("summary") or {})

    @property
    def created(self) -> str | None:
        """Creation time (ISO 8601 UTC); informational, never hashed."""
        return (self.manifest.get("created") or {}).get("time")

    @property
    def determinism(self) -> str:
        return str(self.manifest.get("determinism", "platform"))

    @property
    def tables(self) -> list[str]:
        """Names of the Parquet tables, in the order they were recorded."""
        return list((self.manifest.get("tables") or {}).keys())

    @property
    def files(self) -> list[dict[str, Any]]:
        """Manifest file entries: ``{"path", "hash", "bytes", ["rows", "table"]}``."""
        return list(self.manifest.get("files") or [])

    @property
    def nbytes(self) -> int:
        """Total size of the artifact's files (the manifest excluded)."""
        return sum(int(f.get("bytes", 0)) for f in self.files)

    def rows(self, table: str) -> int:
        """Row count of one table, from the manifest (no file is opened)."""
        return int(self._table_entry(table)["rows"])

    def require_format(self, expected: int, regenerate: str | None = None) -> Artifact:
        """Fail unless the artifact has format version ``expected``; returns self for chaining.

        Args:
            expected: the format version the calling reader understands.
            regenerate: the command that rebuilds it, e.g. ``"hcrmp-data build-kb"``.
        """
        found = self.format_version
        if found == expected:
            return self
        writer = (self.manifest.get("packages") or {}).get("hcrmp-data")
        if found > expected:
            fix = (
                f"it was written by a newer hcrmp-data ({writer}); upgrade hcrmp-data to read it"
                if writer
                else "upgrade hcrmp-data to read it"
            )
        else:
            shown = f"the command that built it (`hcrmp-data show {self.id}`)"
            how = f"`{regenerate}`" if regenerate else shown
            fix = (
                f"regenerate it with {how} (the new artifact gets a new id; "
                f"`hcrmp-data gc --unreachable` removes the old one)"
            )
        raise HcrmpError(
            f"artifact {self.id} ({self.path}) has {self.kind} format version {found}, this hcrmp-data "
            f"reads version {expected}: {fix}"
        )

    def file(self, relpath: str) -> Path:
        """Absolute path of one recorded file; HcrmpError lists the files when it is not there."""
        known = [f["path"] for f in self.files]
        if relpath not in known:
            raise HcrmpError(
                f"artifact {self.id} has no file {relpath!r}; its files are: {', '.join(known) or 'none'}"
            )
        return entry_path(self.path, relpath, self.id)

    def table_paths(self, name: str) -> list[Path]:
        """The Parquet file(s) of one table, in order; HcrmpError when this copy was pruned of them."""
        files = self._table_entry(name)["files"]
        paths = [entry_path(self.path, rel, self.id) for rel in files]
        if paths and not paths[0].is_file():
            pruned = pruned_files(self.path)
            rel = files[0]
            if rel in pruned:
                raise HcrmpError(
                    f"artifact {self.id}: table {name!r} was left out of this copy ({pruned[rel]}); merge the "
                    "home that built it (`hcrmp-data merge`), or rebuild it with the command that made it"
                )
        return paths

    def parquet_glob(self, name: str) -> str:
        """A path or glob for ``read_parquet`` in DuckDB or Polars, covering all parts of a table."""
        paths = self.table_paths(name)
        if len(paths) == 1:
            return str(paths[0])
        return str(paths[0].parent / "*.parquet")

    def dataset(self, name: str) -> ds.Dataset:
        """A ``pyarrow.dataset`` over the table, for filtered or column-selective scans."""
        import pyarrow.dataset as ds

        return ds.dataset([str(p) for p in self.table_paths(name)], format="parquet")

    def table(self, name: str, columns: list[str] | None = None) -> pa.Table:
        """Load one table (all of its parts, in order) into memory."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        parts = [pq.read_table(p, columns=columns) for p in self.table_paths(name)]
        return parts[0] if len(parts) == 1 else pa.concat_tables(parts)

    def duckdb(self, con: duckdb.DuckDBPyConnection | None = None) -> duckdb.DuckDBPyConnection:
        """A DuckDB connection with one view per table, named after the table."""
        import duckdb

        con = con if con is not None else duckdb.connect()
        for name in self.tables:
            files = ", ".join("'" + str(p).replace("'", "''") + "'" for p in self.table_paths(name))
            con.execute(f'CREATE OR REPLACE VIEW "{name}" AS SELECT * FROM read_parquet([{files}])')
        return con

    def _table_entry(self, name: str) -> dict[str, Any]:
        tables = self.manifest.get("tables") or {}
        if name not in tables:
            raise HcrmpError(
                f"artifact {self.id} has no table {name!r}; its tables are: {', '.join(tables) or 'none'}"
            )
        return dict(tables[name])


def looks_like_id(text: str) -> bool:
    """True when ``text`` is an id or a prefix of one (``kind-<hex>``), not a filesystem path."""
    if "/" in text or text.startswith("."):
        return False
    kind, sep, rest = text.rpartition("-")
    return bool(sep and kind and rest and all(c in "0123456789abcdef" for c in rest)) or is_artifact_id(text)
