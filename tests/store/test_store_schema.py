"""Schema registry: every area's schemas module is found, and schemas describe themselves."""

from __future__ import annotations

from pathlib import Path

import pytest

import hcrmp_data
from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import Column, TableSchema
from hcrmp_data.store.schema import load_schema_modules


def test_every_area_schemas_module_is_loaded() -> None:
    expected = sorted(
        f"hcrmp_data.{p.parent.name}.schemas"
        for base in hcrmp_data.__path__
        for p in Path(base).glob("*/schemas.py")
    )
    assert load_schema_modules() == expected


def test_schema_json_and_duplicate_columns() -> None:
    schema = TableSchema("steps", [Column("x", "float32", "m", "position", frame="ego")], "per step")
    assert schema.to_dict() == {
        "name": "steps",
        "description": "per step",
        "columns": [{"name": "x", "type": "float32", "unit": "m", "description": "position", "frame": "ego"}],
    }
    with pytest.raises(HcrmpError, match="column 'x' is declared twice"):
        TableSchema("steps", [Column("x", "int8"), Column("x", "int8")])
