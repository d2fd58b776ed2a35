"""Filling an artifact's temporary directory: tables, files, summary; then the manifest, last.

Every file the writer itself writes appears atomically (``name.partial`` then rename), so after a kill
the temporary directory holds only whole files and a rerun can keep them: stage code may call
``writer.has_table(name)`` to skip work it already did. Files written by libraries through
``writer.path(relpath)`` are the stage's to make resumable (write elsewhere, then rename).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import re
import socket
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.config import canonical_json
from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import hashing, platform
from hcrmp_data.store.artifact import MANIFEST_NAME, MANIFEST_VERSION, entry_path
from hcrmp_data.store.ids import ArtifactSpec
from hcrmp_data.store.schema import schema_for

if TYPE_CHECKING:
    import pyarrow as pa

    from hcrmp_data.store.appender import TableAppender

DEFAULT_ROW_GROUP_ROWS = 256_000  # DuckDB parallelises per row group; ~100k-1M rows is its sweet spot
DEFAULT_ROWS_PER_FILE = 4_000_000  # a few files of a few hundred MB, never one file per episode
PARTIAL_SUFFIX = ".partial"
TABLES_SIDECAR = ".hcrmp-tables.json"  # table layout, kept across a resumed build
PART_TEMPLATE = "part-{:05d}.parquet"
_TABLE_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_-]*$")

SortKeys = Sequence[tuple[str, str]]


def fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    """Make a rename inside ``path`` durable (no-op where directories cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _check_relpath(relpath: str | os.PathLike[str]) -> Path:
    rel = Path(relpath)
    if rel.is_absolute() or not rel.parts or any(p in ("..", "") or p.startswith(".") for p in rel.parts):
        raise HcrmpError(
            f"artifact file {str(relpath)!r}: use a relative path without '..' or dot-files "
            "(names starting with '.' are reserved for the store)"
        )
    if rel.as_posix() == MANIFEST_NAME:
        raise HcrmpError(f"artifact file {MANIFEST_NAME!r} is written by the store; use set_summary()")
    if rel.name.endswith(PARTIAL_SUFFIX):
        raise HcrmpError(f"artifact file {str(relpath)!r}: the suffix {PARTIAL_SUFFIX} is reserved")
    return rel


class ArtifactWriter:
    """Handed to a stage's ``build_fn``: everything it writes lands in ``self.dir``."""

    def __init__(self, spec: ArtifactSpec, directory: Path) -> None:
        self.spec = spec
        self.id = spec.id
        self.kind = spec.kind
        self.dir = Path(directory)
        self._summary: dict[str, Any] = {}
        self._sidecar = self.dir / TABLES_SIDECAR
        self._tables: dict[str, dict[str, Any]] = self._load_sidecar()

    def __repr__(self) -> str:
        return f"ArtifactWriter({self.id!r}, dir={str(self.dir)!r})"

    def path(self, relpath: str | os.PathLike[str]) -> Path:
        """Absolute path for a file a library writes itself (parents created); it is hashed at the end."""
        target = self.dir / _check_relpath(relpath)
        target.parent.mkdir(parents=True, exist_ok=True)
        return target

    def exists(self, relpath: str | os.PathLike[str]) -> bool:
        """True when a file is already there (e.g. kept from a killed run that is being resumed)."""
        return (self.dir / _check_relpath(relpath)).is_file()

    def write_bytes(self, relpath: str | os.PathLike[str], data: bytes) -> Path:
        """Write one file atomically and durably."""
        target = self.path(relpath)
        partial = target.with_name(target.name + PARTIAL_SUFFIX)
        with partial.open("wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(partial, target)
        return target

    def write_json(self, relpath: str | os.PathLike[str], data: Any) -> Path:
        """Write canonical JSON (sorted keys), so equal data gives equal bytes and hashes."""
        return self.write_bytes(relpath, (canonical_json(data) + "\n").encode("ascii"))

    def has_table(self, name: str) -> bool:
        """True when ``write_table(name, ...)`` completed, in this run or a killed one being resumed."""
        entry = self._tables.get(name)
        return bool(entry) and all(entry_path(self.dir, f, self.id, TABLES_SIDECAR).is_file() for f in entry["files"])

    def write_table(
        self,
        name: str,
        table: pa.Table,
        sort_by: SortKeys | None = None,
        row_group_size: int | None = None,
        rows_per_file: int | None = None,
        compression: str = "zstd",
    ) -> list[Path]:
        """Write a table as ``<name>.parquet``, or ``<name>/part-NNNNN.parquet`` when it is large.

        Args:
            name: table name (letters, digits, ``_``, ``-``); also the DuckDB view name.
            table: the data; checked against a registered schema for this kind, if any.
            sort_by: e.g. ``[("episode", "ascending"), ("step", "ascending")]``; a stable sort, so the
                stored order (and hash) is fixed for a given input.
            row_group_size: rows per row group (default 256k).
            rows_per_file: split into several files above this many rows (default 4M).
            compression: Parquet codec; it does not change the content hash.
        """
        import pyarrow.parquet as pq

        row_group_size, rows_per_file = self._check_table(
            name, table.schema, sort_by, row_group_size, rows_per_file
        )
        registered = schema_for(self.kind, name)
        if registered is not None:
            registered.check(table, f"artifact {self.id}")
        if sort_by:
            table = table.sort_by([(key, order) for key, order in sort_by])

        self._remove_table_files(name)
        if table.num_rows <= rows_per_file:
            slices = [(f"{name}.parquet", table)]
        else:
            slices = [
                (f"{name}/{PART_TEMPLATE.format(i)}", table.slice(start, rows_per_file))
                for i, start in enumerate(range(0, table.num_rows, rows_per_file))
            ]
        written = []
        for relpath, part in slices:
            target = self.path(relpath)
            partial = target.with_name(target.name + PARTIAL_SUFFIX)
            pq.write_table(
                part,
                partial,
                row_group_size=row_group_size,
                compression=compression,
                write_statistics=True,
            )
            fsync_file(partial)
            os.replace(partial, target)
            written.append(target)
        self._register_table(name, [relpath for relpath, _ in slices], sort_by, row_group_size)
        return written

    def table_writer(
        self,
        name: str,
        schema: pa.Schema,
        sort_by: SortKeys | None = None,
        row_group_size: int | None = None,
        rows_per_file: int | None = None,
        compression: str = "zstd",
    ) -> TableAppender:
        """Stream a table too big to hold in memory, e.g. episode by episode, into the same layout.

        Use as a context manager and call ``.write(table_or_batch)``; rows must arrive already in
        ``sort_by`` order (checked: an out-of-order append is an error, never a silent re-sort). The
        files, row groups and hashes equal those of ``write_table`` on the concatenated rows. The
        table counts as written (``has_table``) only after the ``with`` block exits cleanly.
        """
        from hcrmp_data.store.appender import TableAppender

        row_group_size, rows_per_file = self._check_table(
            name, schema, sort_by, row_group_size, rows_per_file
        )
        registered = schema_for(self.kind, name)
        if registered is not None:
            registered.check(schema.empty_table(), f"artifact {self.id}")
        self._remove_table_files(name)
        return TableAppender(self, name, schema, sort_by, row_group_size, rows_per_file, compression)

    def set_summary(self, summary: Mapping[str, Any]) -> None:
        """Merge stage figures (metrics, counts) into the manifest's ``summary``; must be JSON-able."""
        try:
            merged = {**self._summary, **dict(summary)}
            self._summary = json.loads(canonical_json(merged))
        except (TypeError, ValueError) as exc:
            raise HcrmpError(f"artifact {self.id}: summary is not JSON-able without NaN ({exc})") from exc

    # -- internals -------------------------------------------------------------------------------

    def _check_table(
        self,
        name: str,
        schema: pa.Schema,
        sort_by: SortKeys | None,
        row_group_size: int | None,
        rows_per_file: int | None,
    ) -> tuple[int, int]:
        if not _TABLE_NAME_RE.match(name):
            raise HcrmpError(f"table name {name!r}: use letters, digits, '_' and '-' only")
        names = schema.names
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise HcrmpError(f"table {name!r}: column {duplicates[0]!r} appears twice")
        unknown = [key for key, _ in sort_by or () if key not in names]
        if unknown:
            raise HcrmpError(f"table {name!r}: sort key {unknown[0]!r} is not a column")
        row_group_size = row_group_size or DEFAULT_ROW_GROUP_ROWS
        rows_per_file = rows_per_file or DEFAULT_ROWS_PER_FILE
        if row_group_size < 1 or rows_per_file < 1:
            raise HcrmpError(f"table {name!r}: row_group_size and rows_per_file must be >= 1")
        return row_group_size, rows_per_file

    def _register_table(
        self, name: str, files: list[str], sort_by: SortKeys | None, row_group_size: int
    ) -> None:
        self._tables[name] = {
            "files": files,
            "sort_by": [list(k) for k in sort_by] if sort_by else None,
            "row_group_size": row_group_size,
        }
        self._save_sidecar()

    def _load_sidecar(self) -> dict[str, dict[str, Any]]:
        """Tables written by an earlier, killed run: from the sidecar, or from a manifest written
        just before the kill (finalize removes the sidecar after writing the manifest)."""
        try:
            return dict(json.loads(self._sidecar.read_text(encoding="utf-8")))
        except (FileNotFoundError, json.JSONDecodeError):
            pass
        try:
            tables = json.loads((self.dir / MANIFEST_NAME).read_text(encoding="utf-8"))["tables"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError, TypeError):
            return {}
        keep = ("files", "sort_by", "row_group_size")
        return {name: {k: entry[k] for k in keep} for name, entry in tables.items()}

    def _save_sidecar(self) -> None:
        partial = self._sidecar.with_name(self._sidecar.name + PARTIAL_SUFFIX)
        partial.write_text(json.dumps(self._tables, indent=1), encoding="utf-8")
        os.replace(partial, self._sidecar)

    def _remove_table_files(self, name: str) -> None:
        for relpath in (self._tables.pop(name, None) or {}).get("files", []):
            entry_path(self.dir, relpath, self.id, TABLES_SIDECAR).unlink(missing_ok=True)
        single = self.dir / f"{name}.parquet"
        single.unlink(missing_ok=True)
        parts = self.dir / name
        if parts.is_dir():
            for part in parts.glob("part-*.parquet"):
                part.unlink()

    def _content_files(self) -> list[Path]:
        """Files that belong to the artifact: everything but store internals and partial writes."""
        files = []
        for path in sorted(self.dir.rglob("*")):
            rel = path.relative_to(self.dir)
            if any(p.startswith(".") for p in rel.parts) or rel.as_posix() == MANIFEST_NAME:
                continue
            if path.is_symlink():
                raise HcrmpError(
                    f"artifact {self.id}: {rel.as_posix()} is a symbolic link; write the file itself (an artifact "
                    "holds plain files only: verify and merge refuse links)"
                )
            if path.is_file() and path.name.endswith(PARTIAL_SUFFIX):
                path.unlink()
                continue
            if path.is_file():
                files.append(path)
        return files

    def finalize(self, input_hashes: Mapping[str, str]) -> dict[str, Any]:
        """Hash every file, then write ``manifest.json`` last; returns the manifest (Store.build calls it)."""
        entries = []
        table_of = {f: t for t, e in self._tables.items() if self.has_table(t) for f in e["files"]}
        for path in self._content_files():
            rel = path.relative_to(self.dir).as_posix()
            fsync_file(path)
            entry: dict[str, Any] = {"path": rel, "bytes": path.stat().st_size}
            if path.suffix == ".parquet":
                digest, rows = hashing.parquet_hash(path)
                entry.update(hash=digest, rows=rows)
                if rel in table_of:
                    entry["table"] = table_of[rel]
            else:
                entry["hash"] = hashing.file_hash(path)
            entries.append(entry)
        by_path = {e["path"]: e for e in entries}
        tables: dict[str, Any] = {}
        for name, meta in self._tables.items():
            if not self.has_table(name):
                continue
            tables[name] = {
                "files": meta["files"],
                "rows": sum(by_path[f]["rows"] for f in meta["files"]),
                "columns": _columns(entry_path(self.dir, meta["files"][0], self.id, TABLES_SIDECAR)),
                "sort_by": meta["sort_by"],
                "row_group_size": meta["row_group_size"],
            }
        now = _dt.datetime.now(_dt.UTC)  # microseconds: "latest" must order quick successive builds
        manifest = {
            "manifest_version": MANIFEST_VERSION,
            "id": self.id,
            "kind": self.kind,
            "format_version": self.spec.format_version,
            "impl_version": self.spec.impl_version,
            "determinism": self.spec.determinism,
            "config": dict(self.spec.config),
            "inputs": list(self.spec.inputs),
            "input_hashes": dict(input_hashes),
            "content_hash": hashing.combine_hashes({e["path"]: e["hash"] for e in entries}),
            "files": entries,
            "tables": tables,
            "summary": self._summary,
            "packages": platform.package_versions(),
            "platform": platform.fingerprint(),
            "policy": platform.policy_checks(),
            "created": {
                "time": now.strftime("%Y-%m-%dT%H:%M:%S.%fZ"),
                "host": socket.gethostname(),
                "argv": list(sys.argv),
            },
        }
        text = json.dumps(manifest, indent=2, sort_keys=False, allow_nan=False) + "\n"
        self._write_internal(MANIFEST_NAME, text.encode("utf-8"))
        self._sidecar.unlink(missing_ok=True)  # store bookkeeping never ships in the artifact
        return manifest

    def _write_internal(self, name: str, data: bytes) -> None:
        """Atomic write of a store-owned file (the manifest) into the temp directory."""
        target = self.dir / name
        partial = target.with_name(target.name + PARTIAL_SUFFIX)
        with partial.open("wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(partial, target)
        fsync_dir(self.dir)


def _columns(path: Path) -> list[dict[str, str]]:
    import pyarrow.parquet as pq

    schema = pq.read_schema(path)
    return [{"name": f.name, "type": hashing.type_text(f.type)} for f in schema]
