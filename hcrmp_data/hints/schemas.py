"""Table schemas of the ``hints`` artifact (and of the SCM tables a training/eval run writes)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hcrmp_data.store import Column, TableSchema, register_schema

if TYPE_CHECKING:
    import pyarrow as pa

KIND = "hints"

HINTS = TableSchema("hints", [
    Column("prompt_hash", "string", None, "sha256(template version, condition canonical bytes)[:16]"),
    Column("sample", "int16", None, "sample index 0..K-1 of this condition"),
    Column("condition_key", "int64", None, "mixed-radix key of the condition grid cell"),
    Column("condition_json", "string", None, "canonical JSON of the condition's bins"),
    Column("scenario", "string", None, "the condition's scenario (for grouping)"),
    Column("density", "string", None, "the condition's density class (for grouping)"),
    Column("seed", "int64", None, "derive_seed(run seed, 'hint', prompt_hash, sample)"),
    Column("backend", "string", None, "surrogate or openai"),
    Column("model", "string", None, "model name (surrogate-rules/N for the surrogate)"),
    Column("temperature", "float64", None, "sampling temperature"),
    Column("template_version", "string", None, "prompt template version"),
    Column("kb_id", "string", None, "KB index artifact id; null without retrieval"),
    Column("kb_ids", "list<string>", None, "retrieved passage ids, best first (top-3)"),
    Column("kb_scores", "list<float32>", None, "their cosine scores"),
    Column("prompt", "string", None, "the rendered user prompt"),
    Column("response", "string", None, "the raw response text (null when none came back)"),
    Column("status", "string", None, "parse status: ok or a malformed kind (hints.parse.STATUSES)"),
    Column("status_detail", "string", None, "what was malformed"),
    Column("parsed", "bool", None, "status == 'ok'"),
    Column("scenario_class", "string", None, "ASR scenario class the response gave"),
    Column("scenario_vec", "list<float32>", None, "ASR scenario-level vector (4)"),
    Column("object_vec", "list<float32>", None, "ASR object-level vector (9), low-density compensated"),
    Column("raw_safety", "float64", None, "CSA raw weight from the response"),
    Column("raw_efficiency", "float64", None, "CSA raw weight"),
    Column("raw_comfort", "float64", None, "CSA raw weight"),
    Column("safety", "float64", None, "CSA weight after anchoring to the passages' priors"),
    Column("efficiency", "float64", None, "anchored weight"),
    Column("comfort", "float64", None, "anchored weight"),
    Column("hallucinated", "bool", None, "surrogate: its hallucination model fired (null for real LLMs)"),
    Column("hallucination_kinds", "list<string>", None, "which kinds (wrong_scenario, dropped_agent, ...)"),
    Column("latency_ms", "float64", "ms", "response time (drawn for the surrogate, measured for openai)"),
    Column("prompt_tokens", "int32", None, "prompt tokens when the server reports them"),
    Column("completion_tokens", "int32", None, "completion tokens when the server reports them"),
], description="K sampled responses per distinct condition, parsed, ASR-encoded and CSA-anchored")

LOOKUPS = TableSchema("lookups", [
    Column("run_seed", "int64", None, "seed of the run that asked"),
    Column("episode", "int32", None, "episode of the run"),
    Column("step", "int32", None, "control step of the hint period"),
    Column("prompt_hash", "string", None, "the condition asked for"),
    Column("condition_key", "int64", None, "its grid key"),
    Column("scenario", "string", None, "the condition's scenario"),
    Column("density", "string", None, "the condition's density class"),
    Column("outcome", "string", None,
           "delivered, late->fallback, invalid->fallback, miss->fallback, miss->default (a miss on an empty bank) or "
           "bank_empty->default (late or invalid on an empty bank)"),
    Column("sample", "int16", None, "sample drawn (-1 on a miss)"),
    Column("latency_ms", "float64", "ms", "latency drawn for this request (NaN on a miss)"),
    Column("source_prompt_hash", "string", None, "whose hint was used (the fallback entry's condition)"),
    Column("source_sample", "int16", None, "its sample index (-1 for the fixed default)"),
    Column("distance", "float32", None, "SCM vector distance to the fallback entry (0 when delivered)"),
    Column("bank_size", "int32", None, "memory bank entries at the time of the lookup"),
    Column("safety", "float64", None, "weight used"),
    Column("efficiency", "float64", None, "weight used"),
    Column("comfort", "float64", None, "weight used"),
], description="every Semantic Cache lookup of a run")

MISSES = TableSchema("misses", [
    Column("prompt_hash", "string", None, "a condition the hints dataset did not hold"),
    Column("condition_key", "int64", None, "its grid key"),
    Column("condition_json", "string", None, "its canonical JSON (what gen-hints --top-up reads)"),
    Column("count", "int32", None, "lookups that missed it"),
], description="conditions a run asked for and the hints artifact lacked")

for _schema in (HINTS,):
    register_schema(KIND, _schema)


def arrow_schema(schema: TableSchema) -> pa.Schema:
    """The Arrow schema of a declared table (``list<...>`` included): for workers and empty tables."""
    import pyarrow as pa

    fields = []
    for column in schema.columns:
        if column.type.startswith("list<"):
            tp = pa.list_(pa.type_for_alias(column.type[5:-1]))
        else:
            tp = pa.type_for_alias(column.type)
        fields.append(pa.field(column.name, tp))
    return pa.schema(fields)
