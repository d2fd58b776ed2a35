"""Table schemas of the ``checkpoint`` and ``eval`` artifacts (registered with the store)."""

from __future__ import annotations

from hcrmp_data.hints.schemas import LOOKUPS, MISSES, arrow_schema
from hcrmp_data.names import METRIC_NAMES
from hcrmp_data.rollout.schemas import EPISODES as ROLLOUT_EPISODES
from hcrmp_data.rollout.schemas import STEPS as ROLLOUT_STEPS
from hcrmp_data.store import Column, TableSchema, register_schema

CHECKPOINT_KIND = "checkpoint"
EVAL_KIND = "eval"

_RUN = [
    Column("checkpoint", "string", None, "checkpoint artifact id"),
    Column("method", "string", None, "--method of the checkpoint"),
    Column("train_seed", "int64", None, "the checkpoint's training seed (the bootstrap's unit)"),
]

EVAL_EPISODES = TableSchema("episodes", [*_RUN, *ROLLOUT_EPISODES.columns],
                            description="one row per (checkpoint, evaluation episode); seeds >= 2**31")
EVAL_STEPS = TableSchema("steps", [
    Column("checkpoint", "string", None, "checkpoint artifact id"),
    *ROLLOUT_STEPS.columns,
    Column("hint_safety", "float32", None, "lambda in force (safety)"),
    Column("hint_efficiency", "float32", None, "lambda in force (efficiency)"),
    Column("hint_comfort", "float32", None, "lambda in force (comfort)"),
], description="one row per control step of every evaluation episode (obs is the raw state, no hints)")

EVAL_METRICS = TableSchema("metrics", [
    Column("method", "string", None, "--method"),
    Column("paper_row", "string", None, "the paper's row it reproduces (empty: none)"),
    Column("scenario", "string", None, "evaluation scenario"),
    Column("density", "string", None, "evaluation density"),
    Column("seeds", "int32", None, "training seeds (checkpoints)"),
    Column("episodes", "int32", None, "episodes per seed"),
    Column("ci", "string", None, "seeds+episodes (hierarchical bootstrap) or episodes (one seed)"),
    *[c for m in METRIC_NAMES for c in (
        Column(m, "float64", None, f"{m}: mean over episodes (SR, CR in %)"),
        Column(f"{m}_lo", "float64", None, f"{m}: CI lower bound"),
        Column(f"{m}_hi", "float64", None, f"{m}: CI upper bound"),
    )],
], description="the paper's metrics table with bootstrap confidence intervals")

for _kind, _schemas in ((CHECKPOINT_KIND, (LOOKUPS, MISSES)), (EVAL_KIND, (EVAL_EPISODES, EVAL_STEPS, EVAL_METRICS,
                                                                          LOOKUPS, MISSES))):
    for _schema in _schemas:
        register_schema(_kind, _schema)

__all__ = ["CHECKPOINT_KIND", "EVAL_EPISODES", "EVAL_KIND", "EVAL_METRICS", "EVAL_STEPS", "LOOKUPS", "METRIC_NAMES",
           "MISSES", "arrow_schema"]
