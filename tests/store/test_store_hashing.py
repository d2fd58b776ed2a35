"""The logical Parquet hash: blind to storage choices, sensitive to every value, name and type."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from hcrmp_data.store import file_hash, parquet_hash, table_hash
from hcrmp_data.store.hashing import type_text

from .helpers import steps_table


def _nested() -> pa.Table:
    return pa.table(
        {
            "id": pa.array([1, 2, None, 4], type=pa.int64()),
            "x": pa.array([0.5, float("nan"), None, -0.0], type=pa.float64()),
            "flag": pa.array([True, None, False, True]),
            "name": pa.array(["a", None, "ccc", ""]),
            "vec": pa.array([[1.0, 2.0], None, [], [3.0]], type=pa.list_(pa.float32())),
            "emb": pa.array([[1, 2], [3, 4], None, [7, 8]], type=pa.list_(pa.int16(), 2)),
            "pos": pa.array(
                [{"x": 1.0, "y": 2.0}, None, {"x": 5.0, "y": None}, {"x": 7.0, "y": 8.0}],
                type=pa.struct([("x", pa.float64()), ("y", pa.float64())]),
            ),
            "t": pa.array([0, 1, None, 3], type=pa.timestamp("ms", tz="UTC")),
        }
    )


def test_known_answer() -> None:
    # Pinned so a change to the hash definition is a deliberate, documented act (docs/store.md):
    # every stored artifact would fail `verify`. Bump hashing.LOGICAL_SCHEME instead of editing this.
    table = pa.table({"episode": pa.array([0, 0, 1], pa.int32()), "v": pa.array([0.5, None, 2.0])})
    assert table_hash(table) == "arrow1:0603463d1d25e9349d298e169ce2434e86ef6f2c7fe245babc087fbc9b455b31"


@pytest.mark.parametrize("table", [steps_table(), _nested()], ids=["flat", "nested"])
def test_storage_choices_do_not_change_the_hash(tmp_path: Path, table: pa.Table) -> None:
    reference = table_hash(table)
    variants = {
        "zstd-rg2": {"compression": "zstd", "row_group_size": 2},
        "none-rg1000": {"compression": "none", "row_group_size": 1000},
        "snappy-nodict": {"compression": "snappy", "use_dictionary": False},
    }
    for name, options in variants.items():
        path = tmp_path / f"{name}.parquet"
        pq.write_table(table, path, **options)
        assert parquet_hash(path) == (reference, table.num_rows), name
    rechunked = pa.Table.from_batches(table.to_batches(max_chunksize=1))
    assert table_hash(rechunked) == reference


def test_slices_and_chunks_hash_by_value() -> None:
    table = _nested()
    tail = table.slice(1)
    rebuilt = pa.Table.from_pylist(tail.to_pylist(), schema=table.schema)
    assert table_hash(tail) == table_hash(rebuilt)
    assert table_hash(pa.concat_tables([table.slice(0, 2), table.slice(2)])) == table_hash(table)


def test_dictionary_and_large_types_are_logical_equals() -> None:
    plain = pa.table({"lane": pa.array(["a", "b", "a", None])})
    encoded = pa.table({"lane": pa.array(["a", "b", "a", None]).dictionary_encode()})
    large = pa.table({"lane": pa.array(["a", "b", "a", None], type=pa.large_string())})
    assert table_hash(plain) == table_hash(encoded) == table_hash(large)


def test_nan_payloads_are_canonical() -> None:
    odd_nan = np.array([0x7FF8000000000001], dtype=np.uint64).view(np.float64)
    a = pa.table({"x": pa.array(odd_nan)})
    b = pa.table({"x": pa.array([float("nan")])})
    assert table_hash(a) == table_hash(b)


@pytest.mark.parametrize(
    "other",
    [
        pa.table({"a": pa.array([1, 2, 4], pa.int64())}),  # a value
        pa.table({"a": pa.array([2, 1, 3], pa.int64())}),  # the order
        pa.table({"b": pa.array([1, 2, 3], pa.int64())}),  # a name
        pa.table({"a": pa.array([1, 2, 3], pa.int32())}),  # a type
        pa.table({"a": pa.array([1, None, 3], pa.int64())}),  # a null
        pa.table({"a": pa.array([1, 2], pa.int64())}),  # the length
        pa.table({"a": pa.array([0.0, -0.0, 1.0])}).select([0]).rename_columns(["a"]),  # -0.0 is not 0.0
    ],
)
def test_any_logical_change_changes_the_hash(other: pa.Table) -> None:
    assert table_hash(other) != table_hash(pa.table({"a": pa.array([1, 2, 3], pa.int64())}))


def test_null_slots_do_not_leak_garbage() -> None:
    # Same logical strings, different bytes hidden under the null slot.
    values = pa.array(["keep", "hidden-garbage", "x"])
    masked = pa.StringArray.from_buffers(
        3, values.buffers()[1], values.buffers()[2], pa.array([True, False, True]).buffers()[1], 1
    )
    assert table_hash(pa.table({"s": masked})) == table_hash(pa.table({"s": pa.array(["keep", None, "x"])}))


def test_nullability_is_part_of_the_type() -> None:
    schema = pa.schema([pa.field("a", pa.int64(), nullable=False)])
    assert table_hash(pa.table({"a": [1]}, schema=schema)) != table_hash(pa.table({"a": [1]}))


def test_type_text_drops_physical_details() -> None:
    assert type_text(pa.list_(pa.float32())) == type_text(pa.large_list(pa.field("element", pa.float32())))
    assert type_text(pa.dictionary(pa.int32(), pa.string())) == "string"
    assert type_text(pa.list_(pa.int8(), 3)) == "fixed_size_list<int8>[3]"


def test_file_hash_is_sha256_of_bytes(tmp_path: Path) -> None:
    path = tmp_path / "blob.bin"
    path.write_bytes(b"abc")
    assert file_hash(path) == "sha256:ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"


def test_view_layouts_hash_like_their_plain_types() -> None:
    strings = pa.array(["x", None, "yz"])
    assert table_hash(pa.table({"s": strings})) == table_hash(pa.table({"s": strings.cast(pa.string_view())}))
    lists = pa.array([[1], None, [2, 3], []], pa.list_(pa.int64()))
    views = pa.ListViewArray.from_arrays(
        pa.array([5, 0, 0, 3]),
        pa.array([1, 0, 2, 0]),
        pa.array([2, 3, 99, 99, 99, 1]),
        mask=pa.array([False, True, False, False]),
    )
    assert table_hash(pa.table({"v": lists})) == table_hash(pa.table({"v": views}))


ROUND_TRIP_TYPES = {
    "date32": pa.array([0, None, 19000], pa.date32()),
    "time32": pa.array([1, None, 3], pa.time32("ms")),
    "timestamp_ns": pa.array([1, None, 3], pa.timestamp("ns")),
    "duration": pa.array([1, None, 3], pa.duration("s")),
    "uint32": pa.array([1, None, 2**32 - 1], pa.uint32()),
    "float16": pa.array(np.array([1.5, np.nan, 2], dtype=np.float16)),
    "decimal": pa.array([1, None, -4], pa.decimal128(5, 2)),
    "large_list": pa.array([[1], None, [2, 3]], pa.large_list(pa.int64())),
    "map": pa.array([[("a", 1)], None, [("b", 2), ("c", None)]], pa.map_(pa.string(), pa.int64())),
    "null": pa.nulls(3),
    "dotted.name": pa.array([1, 2, 3]),
    "binary": pa.array([b"x", None, b"\x00\x01"]),
    "fixed_binary": pa.array([b"ab", None, b"cd"], pa.binary(2)),
    "list_of_struct": pa.array([[{"x": 1}], [], None], pa.list_(pa.struct([("x", pa.int8())]))),
}


@pytest.mark.parametrize("name", sorted(ROUND_TRIP_TYPES))
def test_in_memory_hash_equals_stored_hash(tmp_path: Path, name: str) -> None:
    # (date64 is the exception: Parquet stores it as date32, so only the stored hash is recorded)
    table = pa.table({name: ROUND_TRIP_TYPES[name], "row": pa.array([0, 1, 2])})
    path = tmp_path / "t.parquet"
    pq.write_table(table, path)
    assert parquet_hash(path)[0] == table_hash(table)


def test_empty_tables_hash() -> None:
    empty = pa.table({"a": pa.chunked_array([], pa.int64())})
    assert table_hash(empty) == table_hash(pa.table({"a": pa.array([], pa.int64())}))
