"""Table schemas of the ``kb`` artifact, registered with the store (``hcrmp-data describe kb``)."""

from __future__ import annotations

from hcrmp_data.store import Column, TableSchema, register_schema

KB_KIND = "kb"
PASSAGES_TABLE = "passages"

PASSAGES_SCHEMA = TableSchema(
    name=PASSAGES_TABLE,
    description=(
        "One row per corpus passage, sorted by id; row i is vector i of index.faiss. "
        "Bounds are the passage's prior on the critic weights (unbounded = [0, 1])."
    ),
    columns=[
        Column("position", "int32", None, "row of this passage's vector in index.faiss"),
        Column("id", "string", None, "stable passage id, e.g. ovt-012"),
        Column("text", "string", None, "the rule in this project's own words"),
        Column("situation", "string", None, "when the rule applies, in plain words (may be empty)"),
        Column("questions", "list<string>", None, "questions the passage answers (doc2query; may be empty)"),
        Column("source", "string", None, "the public instrument it restates"),
        Column("provision", "string", None, "article/rule number or section topic within the source"),
        Column("jurisdiction", "string", None, "where the source applies (international, uk, de, cn, ...)"),
        Column("kind", "string", None, "regulation, guideline, standard or prior"),
        Column("tags", "list<string>", None, "topic tags"),
        Column("scenarios", "list<string>", None, "env scenarios the passage bears on"),
        Column("safety_lo", "float64", None, "lower bound on the safety critic weight"),
        Column("safety_hi", "float64", None, "upper bound on the safety critic weight"),
        Column("efficiency_lo", "float64", None, "lower bound on the efficiency critic weight"),
        Column("efficiency_hi", "float64", None, "upper bound on the efficiency critic weight"),
        Column("comfort_lo", "float64", None, "lower bound on the comfort critic weight"),
        Column("comfort_hi", "float64", None, "upper bound on the comfort critic weight"),
    ],
)

register_schema(KB_KIND, PASSAGES_SCHEMA)
