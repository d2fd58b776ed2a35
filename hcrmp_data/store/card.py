"""The dataset card of a kind: registered table schemas, or what the latest artifact recorded."""

from __future__ import annotations

from typing import Any

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store.artifact import looks_like_id
from hcrmp_data.store.schema import load_schema_modules, registered_kinds, schemas_for
from hcrmp_data.store.store import Store


def dataset_card(kind_or_id: str, store: Store) -> dict[str, Any]:
    """``{"kind", "source", "artifact", "tables": [...]}`` for ``describe``.

    Registered schemas (``hcrmp_data/<area>/schemas.py``) carry units, frames and descriptions;
    without one, the column names and types recorded in the latest artifact's manifest are shown,
    so a kind is never undescribable once it has been built.
    """
    if looks_like_id(kind_or_id):
        artifact = store.open(kind_or_id)
        kind = artifact.kind
    else:
        kind = kind_or_id
        artifact = store.latest(kind)
    load_schema_modules()
    tables = [s.to_dict() for s in schemas_for(kind)]
    source = "registered"
    if not tables and artifact is not None:
        source = "artifact"
        tables = [
            {
                "name": name,
                "description": "",
                "columns": [
                    {"name": c["name"], "type": c["type"], "unit": None, "description": "", "frame": None}
                    for c in artifact.manifest["tables"][name]["columns"]
                ],
            }
            for name in artifact.tables
        ]
    if not tables:
        known = sorted(set(registered_kinds()) | set(store.kinds()))
        raise HcrmpError(
            f"describe: no schema registered for kind {kind!r} and no {kind} artifact to read one from; "
            f"known kinds: {', '.join(known) or 'none'}"
        )
    if artifact is not None:
        for table in tables:
            if table["name"] in artifact.tables:
                table["rows"] = artifact.rows(table["name"])
    return {
        "kind": kind,
        "source": source,
        "artifact": artifact.id if artifact is not None else None,
        "tables": tables,
    }
