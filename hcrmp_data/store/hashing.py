"""Content hashes: plain files by their bytes, Parquet files by their *logical* Arrow content.

Parquet bytes carry writer strings, statistics and page layouts that change between pyarrow versions,
so two identical datasets written by different library versions would hash differently. The logical
hash ("arrow1") is defined by this module alone, from values, never from library-specific encodings:

* a header ``arrow1``, the row count and the column count (each as little-endian int64);
* per column, in schema order: its name (UTF-8, length-prefixed), its type text (see ``type_text``:
  our own spelling, list item names and dictionary encoding left out, ``not null`` kept), and
  its values: the null count, a one-byte-per-row validity mask when there are nulls, then
  - fixed-width values (ints, temporal, decimals, fixed-size binary) as little-endian bytes with
    null slots zeroed; floats the same, with every NaN replaced by the canonical quiet NaN;
  - booleans one byte per row; strings and binaries as int64 lengths then the concatenated bytes;
  - lists as int64 lengths then the child values of the non-null rows (recursively);
  - structs field by field with the parent's nulls pushed into the children; dictionaries decoded;
  - anything else (unions, extension types) through its Python values as canonical JSON.

Row groups, file splits, compression and chunking therefore never change a hash; values, order,
names, types and nullability always do.
"""

from __future__ import annotations

import hashlib
import json
import struct
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pyarrow as pa

LOGICAL_SCHEME = "arrow1"
FILE_SCHEME = "sha256"
_CHUNK = 1 << 20


def file_hash(path: Path) -> str:
    """``sha256:<hex>`` of a file's bytes, read in 1 MiB chunks."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as fh:
        while block := fh.read(_CHUNK):
            digest.update(block)
    return f"{FILE_SCHEME}:{digest.hexdigest()}"


def type_text(tp: pa.DataType) -> str:
    """Canonical, pyarrow-version-independent spelling of an Arrow type (part of the hash)."""
    import pyarrow as pa

    if pa.types.is_dictionary(tp):
        return type_text(tp.value_type)
    if pa.types.is_map(tp):
        return f"map<{type_text(tp.key_type)},{_item_text(tp.item_field)}>"
    if pa.types.is_fixed_size_list(tp):
        return f"fixed_size_list<{_item_text(tp.value_field)}>[{tp.list_size}]"
    if pa.types.is_list(tp) or pa.types.is_large_list(tp) or _is_list_view(tp):
        return f"list<{_item_text(tp.value_field)}>"
    if pa.types.is_struct(tp):
        return "struct<" + ",".join(_field_text(tp.field(i)) for i in range(tp.num_fields)) + ">"
    if pa.types.is_large_string(tp) or _is_view(tp, "string_view"):
        return "string"
    if pa.types.is_large_binary(tp) or _is_view(tp, "binary_view"):
        return "binary"
    return str(tp)


def _is_view(tp: pa.DataType, name: str) -> bool:
    return str(tp) == name


def _is_list_view(tp: pa.DataType) -> bool:
    import pyarrow as pa

    check = getattr(pa.types, "is_list_view", None)
    large = getattr(pa.types, "is_large_list_view", None)
    return bool((check and check(tp)) or (large and large(tp)))


def _item_text(f: pa.Field) -> str:
    return type_text(f.type) + ("" if f.nullable else " not null")


def _field_text(f: pa.Field) -> str:
    return f"{f.name}:{_item_text(f)}"


def table_hash(table: pa.Table) -> str:
    """Logical ``arrow1:<hex>`` hash of an in-memory table (equal to ``parquet_hash`` of its file)."""
    digest = _header(table.num_rows, table.num_columns)
    for i, f in enumerate(table.schema):
        _feed_column(digest, f, table.column(i))
    return f"{LOGICAL_SCHEME}:{digest.hexdigest()}"


def parquet_hash(path: Path) -> tuple[str, int]:
    """Logical hash and row count of one Parquet file, reading one column at a time (bounded memory)."""
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path)
    schema = pf.schema_arrow
    rows = pf.metadata.num_rows
    digest = _header(rows, len(schema.names))
    for f in schema:
        column = pf.read(columns=[f.name], use_threads=True).column(0)
        _feed_column(digest, f, column)
    return f"{LOGICAL_SCHEME}:{digest.hexdigest()}", rows


def _header(rows: int, columns: int) -> Any:
    digest = hashlib.sha256(LOGICAL_SCHEME.encode())
    digest.update(struct.pack("<qq", rows, columns))
    return digest


def _feed_column(digest: Any, f: pa.Field, column: pa.ChunkedArray) -> None:
    import pyarrow as pa

    _feed_bytes(digest, f.name.encode("utf-8"))
    _feed_bytes(digest, (type_text(f.type) + ("" if f.nullable else " not null")).encode("utf-8"))
    if isinstance(column, pa.ChunkedArray):
        array = column.chunk(0) if column.num_chunks == 1 else column.combine_chunks()
    else:
        array = column
    _feed_array(digest, array)


def _feed_bytes(digest: Any, data: bytes) -> None:
    digest.update(struct.pack("<q", len(data)))
    digest.update(data)


def _feed_array(digest: Any, arr: pa.Array) -> None:
    import pyarrow as pa

    tp = arr.type
    if pa.types.is_dictionary(tp):
        arr = arr.dictionary_decode()
        tp = arr.type
    if isinstance(tp, pa.ExtensionType):
        arr = arr.storage
        tp = arr.type
    n = len(arr)
    valid = _validity(arr)
    digest.update(struct.pack("<qq", n, 0 if valid is None else int(n - valid.sum())))
    if valid is not None:
        digest.update(valid.astype(np.uint8).tobytes())
    if pa.types.is_null(tp) or n == 0:
        return
    if pa.types.is_boolean(tp):
        values = arr.fill_null(False).to_numpy(zero_copy_only=False)
        digest.update(np.asarray(values, dtype=np.uint8).tobytes())
    elif pa.types.is_floating(tp):
        dtype = {16: "<f2", 32: "<f4", 64: "<f8"}[tp.bit_width]
        values = _fixed_values(arr, tp.bit_width // 8).view(dtype).reshape(-1)
        nan = np.isnan(values)
        if nan.any():
            values = values.copy()
            values[nan] = np.nan
        if valid is not None:
            values = np.where(valid, values, 0).astype(dtype)
        digest.update(values.astype(dtype, copy=False).tobytes())
    elif _is_fixed_width(tp):
        width = tp.byte_width if pa.types.is_fixed_size_binary(tp) else tp.bit_width // 8
        values = _fixed_values(arr, width)
        if valid is not None:
            values = np.where(valid[:, None], values, 0).astype(np.uint8)
        digest.update(values.tobytes())
    elif _is_binary_like(tp):
        _feed_binary(digest, arr, valid)
    elif pa.types.is_fixed_size_list(tp):
        size = tp.list_size
        child = arr.values.slice(arr.offset * size, n * size)
        if valid is not None and not valid.all():
            rows = np.nonzero(valid)[0]
            child = child.take(pa.array((rows[:, None] * size + np.arange(size)).reshape(-1)))
        _feed_array(digest, child)
    elif pa.types.is_list(tp) or pa.types.is_large_list(tp) or pa.types.is_map(tp) or _is_list_view(tp):
        if _is_list_view(tp):
            starts = np.asarray(arr.offsets, dtype=np.int64)
            lengths = np.asarray(arr.sizes.fill_null(0), dtype=np.int64)
            contiguous = False
        else:
            offsets = np.asarray(arr.offsets, dtype=np.int64)
            starts, lengths = offsets[:-1], np.diff(offsets)
            contiguous = valid is None or bool(valid.all())
        values = arr.values
        if contiguous:
            child = values.slice(int(offsets[0]), int(offsets[-1] - offsets[0]))
        else:
            if valid is not None:
                lengths = np.where(valid, lengths, 0)
            index = np.repeat(starts - np.cumsum(lengths) + lengths, lengths) + np.arange(int(lengths.sum()))
            child = values.take(pa.array(index, type=pa.int64()))
        digest.update(lengths.astype("<i8").tobytes())
        _feed_array(digest, child)
    elif pa.types.is_struct(tp):
        for child in arr.flatten():
            _feed_array(digest, child)
    else:
        values = arr.to_pylist()
        _feed_bytes(digest, json.dumps(values, sort_keys=True, default=repr).encode("utf-8"))


def _validity(arr: pa.Array) -> np.ndarray | None:
    import pyarrow as pa

    if pa.types.is_null(arr.type):
        return np.zeros(len(arr), dtype=bool)
    if arr.null_count == 0:
        return None
    return np.asarray(arr.is_valid().to_numpy(zero_copy_only=False), dtype=bool)


def _is_fixed_width(tp: pa.DataType) -> bool:
    import pyarrow as pa

    return (
        pa.types.is_integer(tp)
        or pa.types.is_temporal(tp)
        or pa.types.is_decimal(tp)
        or pa.types.is_fixed_size_binary(tp)
    ) and not pa.types.is_interval(tp)


def _is_binary_like(tp: pa.DataType) -> bool:
    import pyarrow as pa

    return (
        pa.types.is_string(tp)
        or pa.types.is_large_string(tp)
        or pa.types.is_binary(tp)
        or pa.types.is_large_binary(tp)
        or _is_view(tp, "string_view")
        or _is_view(tp, "binary_view")
    )


def _fixed_values(arr: pa.Array, width: int) -> np.ndarray:
    """The ``len(arr) x width`` bytes of a fixed-width array, honouring its slice offset."""
    buf = arr.buffers()[1]
    raw = np.frombuffer(buf, dtype=np.uint8) if buf is not None else np.zeros(0, dtype=np.uint8)
    start = arr.offset * width
    return raw[start : start + len(arr) * width].reshape(len(arr), width)


def _feed_binary(digest: Any, arr: pa.Array, valid: np.ndarray | None) -> None:
    import pyarrow as pa

    if not (pa.types.is_large_binary(arr.type)):
        arr = arr.cast(pa.large_binary())
    if valid is not None:
        arr = arr.fill_null(b"")
    buffers = arr.buffers()
    offsets = np.frombuffer(buffers[1], dtype="<i8")[arr.offset : arr.offset + len(arr) + 1]
    digest.update(np.diff(offsets).astype("<i8").tobytes())
    data = buffers[2]
    if data is not None and offsets[-1] > offsets[0]:
        digest.update(memoryview(data)[int(offsets[0]) : int(offsets[-1])])


def combine_hashes(entries: dict[str, str]) -> str:
    """One ``sha256:`` hash over ``{relpath: file hash}``: the artifact's content hash."""
    text = json.dumps(sorted(entries.items()), separators=(",", ":"), ensure_ascii=True)
    return f"{FILE_SCHEME}:{hashlib.sha256(text.encode('ascii')).hexdigest()}"
