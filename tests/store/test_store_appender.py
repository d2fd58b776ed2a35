"""Streaming a table episode by episode gives the same files and hashes as write_table."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import ArtifactWriter, Store

from .helpers import spec, steps_table

SORT = [("episode", "ascending"), ("step", "ascending")]


def _episodes(n: int = 10, steps: int = 10) -> list[pa.Table]:
    table = steps_table(n, steps).sort_by(SORT)
    return [table.filter(pa.compute.equal(table["episode"], e)) for e in range(n)]


@pytest.mark.parametrize(("row_group_size", "rows_per_file"), [(16, 40), (7, 1000), (1000, 1000), (10, 30)])
def test_streamed_equals_write_table(store: Store, row_group_size: int, rows_per_file: int) -> None:
    def whole(writer: ArtifactWriter) -> None:
        writer.write_table("steps", steps_table(10, 10), SORT, row_group_size, rows_per_file)

    def streamed(writer: ArtifactWriter) -> None:
        with writer.table_writer("steps", steps_table().schema, SORT, row_group_size, rows_per_file) as out:
            for episode in _episodes():
                out.write(episode)
        assert writer.has_table("steps") and out.rows == 100

    a, _ = store.build(spec(config={"how": "whole", "rg": row_group_size}), whole)
    b, _ = store.build(spec(config={"how": "streamed", "rg": row_group_size}), streamed)
    assert a.manifest["files"] == b.manifest["files"]  # same paths, hashes, rows (and sizes)
    for pa_, pb in zip(a.table_paths("steps"), b.table_paths("steps"), strict=True):
        groups_a = [
            pq.ParquetFile(pa_).metadata.row_group(i).num_rows
            for i in range(pq.ParquetFile(pa_).num_row_groups)
        ]
        groups_b = [
            pq.ParquetFile(pb).metadata.row_group(i).num_rows
            for i in range(pq.ParquetFile(pb).num_row_groups)
        ]
        assert groups_a == groups_b
    assert b.table("steps").equals(a.table("steps"))


def test_out_of_order_rows_are_refused(store: Store) -> None:
    episodes = _episodes()

    def build(writer: ArtifactWriter) -> None:
        with writer.table_writer("steps", episodes[0].schema, SORT) as out:
            out.write(episodes[0])
            out.write(episodes[2])
            out.write(episodes[1])

    with pytest.raises(HcrmpError, match=r"row 20 arrives out of \(episode, step\) order"):
        store.build(spec(), build)
    assert not store.exists(spec().id)
    resumed = ArtifactWriter(spec(), store.tmp_root / spec().id)
    assert not resumed.has_table("steps"), "a stream that failed never counts as written"


def test_schema_mismatch_and_empty_tables(store: Store) -> None:
    schema = steps_table().schema

    def bad(writer: ArtifactWriter) -> None:
        with writer.table_writer("steps", schema) as out:
            out.write(steps_table().drop_columns(["lane"]))

    with pytest.raises(HcrmpError, match="appended rows have schema"):
        store.build(spec(config={"case": "bad"}), bad)

    def empty(writer: ArtifactWriter) -> None:
        with writer.table_writer("steps", schema, SORT):
            pass

    artifact, _ = store.build(spec(config={"case": "empty"}), empty)
    assert artifact.rows("steps") == 0 and artifact.table("steps").schema.equals(schema)
    assert [p.name for p in artifact.table_paths("steps")] == ["steps.parquet"]


def test_descent_inside_one_append_names_its_row(store: Store) -> None:
    rows = steps_table(1, 3).sort_by(SORT)
    swapped = pa.concat_tables([rows.slice(0, 1), rows.slice(2, 1), rows.slice(1, 1)])

    def build(writer: ArtifactWriter) -> None:
        with writer.table_writer("steps", rows.schema, SORT) as out:
            out.write(swapped)

    with pytest.raises(HcrmpError, match="row 2 arrives out of"):
        store.build(spec(), build)
