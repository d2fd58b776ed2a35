"""The artifact store: how every stage's output is named, written, described, found and checked.

Stages only produce content; the store gives it a deterministic id, writes it atomically with a
manifest, and reads it back with format checks. See docs/store.md for the layout and policies.

Example (see docs/store.md for more)::

    from hcrmp_data.store import ArtifactSpec, Store, open_artifact

    spec = ArtifactSpec(kind="kb", format_version=1, impl_version=1, config={"dim": 384})
    artifact, created = Store(home).build(spec, lambda writer: writer.write_table("chunks", table))
    chunks = open_artifact(artifact.id, home).require_format(1, "hcrmp-data build-kb").table("chunks")
"""

from __future__ import annotations

from hcrmp_data.store.appender import TableAppender
from hcrmp_data.store.artifact import MANIFEST_NAME, Artifact
from hcrmp_data.store.hashing import file_hash, parquet_hash, table_hash
from hcrmp_data.store.ids import ArtifactSpec, is_artifact_id, kind_of
from hcrmp_data.store.result import StageResult
from hcrmp_data.store.schema import Column, TableSchema, register_schema, schemas_for
from hcrmp_data.store.store import Store, open_artifact
from hcrmp_data.store.writer import ArtifactWriter

__all__ = [
    "MANIFEST_NAME",
    "Artifact",
    "ArtifactSpec",
    "ArtifactWriter",
    "Column",
    "StageResult",
    "Store",
    "TableAppender",
    "TableSchema",
    "file_hash",
    "is_artifact_id",
    "kind_of",
    "open_artifact",
    "parquet_hash",
    "register_schema",
    "schemas_for",
    "table_hash",
]
