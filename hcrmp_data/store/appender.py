"""Streaming a large table into an artifact, row group by row group, in the ``write_table`` layout.

Rollouts produce millions of rows episode by episode; holding them all to call ``write_table`` once
would cap their size by memory. The appender buffers only up to one row group, writes full row
groups of exactly ``row_group_size`` rows, and rotates files every ``rows_per_file`` rows, so the
result (files, row groups, hashes) is the same as ``write_table`` on the concatenated rows.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

import numpy as np

from hcrmp_data.errors import HcrmpError

if TYPE_CHECKING:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from hcrmp_data.store.writer import ArtifactWriter, SortKeys


class TableAppender:
    """Returned by ``ArtifactWriter.table_writer``; use it as a context manager."""

    def __init__(
        self,
        writer: ArtifactWriter,
        name: str,
        schema: pa.Schema,
        sort_by: SortKeys | None,
        row_group_size: int,
        rows_per_file: int,
        compression: str,
    ) -> None:
        self._writer = writer
        self.name = name
        self.schema = schema
        self._sort_by = list(sort_by or [])
        self._row_group_size = row_group_size
        self._rows_per_file = rows_per_file
        self._compression = compression
        self._buffer: list[pa.Table] = []
        self._buffered = 0
        self._last_row: pa.Table | None = None
        self._file: pq.ParquetWriter | None = None
        self._file_rows = 0
        self._parts: list[Path] = []
        self.rows = 0  # rows accepted so far
        self._closed = False

    def __enter__(self) -> TableAppender:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if kind is None:
            self.close()
        elif self._file is not None:  # leave only .partial files, which the store deletes
            self._file.close()

    def write(self, data: pa.Table | pa.RecordBatch) -> None:
        """Append rows (a table or record batch with exactly the declared schema), in sort order."""
        import pyarrow as pa

        if self._closed:
            raise HcrmpError(f"table {self.name!r}: write() after close()")
        table = pa.Table.from_batches([data]) if isinstance(data, pa.RecordBatch) else data
        if not table.schema.equals(self.schema):
            raise HcrmpError(
                f"table {self.name!r}: appended rows have schema ({_schema_text(table.schema)}), "
                f"declared ({_schema_text(self.schema)})"
            )
        if table.num_rows == 0:
            return
        self._check_order(table)
        self._buffer.append(table)
        self._buffered += table.num_rows
        self.rows += table.num_rows
        if self._buffered >= self._row_group_size:
            self._flush(final=False)

    def close(self) -> list[Path]:
        """Write what is buffered, finish the files and register the table; returns its files."""
        if self._closed:
            return self._parts
        self._flush(final=True)
        if self._file is None and not self._parts:
            self._open_file()  # an empty table is still a table
        self._close_file()
        self._closed = True
        writer = self._writer
        if len(self._parts) == 1:
            single = writer.dir / f"{self.name}.parquet"
            os.replace(self._parts[0], single)
            self._parts[0].parent.rmdir()
            self._parts = [single]
        files = [p.relative_to(writer.dir).as_posix() for p in self._parts]
        writer._register_table(self.name, files, self._sort_by or None, self._row_group_size)
        return self._parts

    # -- internals -------------------------------------------------------------------------------

    def _check_order(self, table: pa.Table) -> None:
        if not self._sort_by:
            return
        import pyarrow as pa
        import pyarrow.compute as pc

        keys = table.select([k for k, _ in self._sort_by])
        probe = pa.concat_tables([self._last_row, keys]) if self._last_row is not None else keys
        order = np.asarray(pc.sort_indices(probe, sort_keys=[tuple(k) for k in self._sort_by]))
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        # The sort is stable, so a row comes before its successor iff it is not greater: a falling
        # rank marks the first row that arrives out of order.
        falls = np.nonzero(rank[1:] < rank[:-1])[0]
        if len(falls):
            offset = self.rows - (1 if self._last_row is not None else 0)
            names = ", ".join(k for k, _ in self._sort_by)
            raise HcrmpError(
                f"table {self.name!r}: row {offset + int(falls[0]) + 1} arrives out of ({names}) order; "
                "append episodes in order, or collect them and use write_table(sort_by=...)"
            )
        self._last_row = keys.slice(keys.num_rows - 1)

    def _flush(self, final: bool) -> None:
        import pyarrow as pa

        if not self._buffer:
            return
        pending = pa.concat_tables(self._buffer)
        self._buffer, self._buffered = [], 0
        while pending.num_rows:
            if self._file is None:
                self._open_file()
            room = self._rows_per_file - self._file_rows
            take = min(room, pending.num_rows)
            if not final:  # only whole row groups, so row groups match write_table's
                full = (take // self._row_group_size) * self._row_group_size
                take = full if take < room else take
                if take == 0:
                    break
            chunk, pending = pending.slice(0, take), pending.slice(take)
            assert self._file is not None
            self._file.write_table(chunk, row_group_size=self._row_group_size)
            self._file_rows += take
            if self._file_rows >= self._rows_per_file:
                self._close_file()
        if pending.num_rows:
            self._buffer, self._buffered = [pending], pending.num_rows

    def _open_file(self) -> None:
        import pyarrow.parquet as pq

        from hcrmp_data.store.writer import PART_TEMPLATE, PARTIAL_SUFFIX

        target = self._writer.path(f"{self.name}/{PART_TEMPLATE.format(len(self._parts))}")
        self._partial = target.with_name(target.name + PARTIAL_SUFFIX)
        self._target = target
        self._file = pq.ParquetWriter(
            self._partial, self.schema, compression=self._compression, write_statistics=True
        )
        self._file_rows = 0

    def _close_file(self) -> None:
        from hcrmp_data.store.writer import fsync_file

        if self._file is None:
            return
        self._file.close()
        self._file = None
        fsync_file(self._partial)
        os.replace(self._partial, self._target)
        self._parts.append(self._target)


def _schema_text(schema: pa.Schema) -> str:
    """A schema on one line (errors are one line on stderr)."""
    return ", ".join(f"{f.name}: {f.type}" for f in schema)
