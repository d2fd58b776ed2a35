"""Table schemas per artifact kind: the dataset card behind ``hcrmp-data describe KIND``.

Each area declares its tables in ``hcrmp_data/<area>/schemas.py`` with ``register_schema``;
``describe`` imports those modules on demand (``load_schema_modules``). When a schema is registered
for a table, ``writer.write_table`` checks the table against it, so the card cannot drift from the data.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.errors import HcrmpError

if TYPE_CHECKING:
    import pyarrow as pa

SCHEMA_MODULE = "schemas"  # hcrmp_data/<area>/schemas.py registers that area's tables

_REGISTRY: dict[str, dict[str, TableSchema]] = {}


@dataclass(frozen=True)
class Column:
    """One column of a table: its Arrow type, unit and coordinate frame, for humans and checks."""

    name: str
    type: str  # Arrow type alias, e.g. "float32", "int64", "string", "list<float32>"
    unit: str | None = None  # physical unit, e.g. "m", "m/s", "s"; None for dimensionless or ids
    description: str = ""
    frame: str | None = None  # coordinate frame, e.g. "ego (x forward, y left)", "SUMO network"

    def to_dict(self) -> dict[str, Any]:
        """JSON form used by ``describe --json``."""
        return {
            "name": self.name,
            "type": self.type,
            "unit": self.unit,
            "description": self.description,
            "frame": self.frame,
        }


@dataclass(frozen=True)
class TableSchema:
    """The columns of one table of an artifact kind, in order."""

    name: str
    columns: Sequence[Column] = field(default_factory=tuple)
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "columns", tuple(self.columns))
        names = [c.name for c in self.columns]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise HcrmpError(f"table schema {self.name!r}: column {duplicates[0]!r} is declared twice")

    def to_dict(self) -> dict[str, Any]:
        """JSON form used by ``describe --json``."""
        return {
            "name": self.name,
            "description": self.description,
            "columns": [c.to_dict() for c in self.columns],
        }

    def check(self, table: pa.Table, where: str) -> None:
        """Raise HcrmpError naming the first column that is missing, unexpected or of another type."""
        import pyarrow as pa

        declared = [c.name for c in self.columns]
        actual = list(table.schema.names)
        missing = [n for n in declared if n not in actual]
        extra = [n for n in actual if n not in declared]
        if missing or extra:
            problem = f"misses column {missing[0]!r}" if missing else f"has undeclared column {extra[0]!r}"
            raise HcrmpError(
                f"{where}: table {self.name!r} {problem}; declared columns are {', '.join(declared)} "
                "(update the table or its register_schema call together)"
            )
        for column in self.columns:
            try:
                expected = pa.type_for_alias(column.type)
            except (ValueError, KeyError):
                continue  # a nested type spelled for humans: names are checked, types are not
            found = table.schema.field(column.name).type
            if pa.types.is_dictionary(found):
                found = found.value_type
            if found != expected:
                raise HcrmpError(
                    f"{where}: column {self.name}.{column.name} is {found}, the schema declares {column.type}"
                )


def register_schema(kind: str, schema: TableSchema) -> None:
    """Declare (or redeclare) the schema of one table of ``kind``; call it at module level."""
    _REGISTRY.setdefault(kind, {})[schema.name] = schema


def schemas_for(kind: str) -> list[TableSchema]:
    """Registered table schemas of ``kind`` in registration order (empty when none)."""
    return list(_REGISTRY.get(kind, {}).values())


def schema_for(kind: str, table: str) -> TableSchema | None:
    """The registered schema of one table, or None."""
    return _REGISTRY.get(kind, {}).get(table)


def registered_kinds() -> list[str]:
    """Kinds with at least one registered table schema."""
    return sorted(_REGISTRY)


def load_schema_modules() -> list[str]:
    """Import every ``hcrmp_data/<area>/schemas.py`` so their schemas are registered.

    Areas are found by directory, not by ``pkgutil``, so an area without ``__init__.py`` (a namespace
    package) is not silently left out of the dataset card.
    """
    import hcrmp_data

    loaded = []
    for base in hcrmp_data.__path__:
        for area in sorted(Path(base).iterdir()):
            if not (area / f"{SCHEMA_MODULE}.py").is_file() or not area.name.isidentifier():
                continue
            name = f"hcrmp_data.{area.name}.{SCHEMA_MODULE}"
            importlib.import_module(name)
            loaded.append(name)
    return loaded
