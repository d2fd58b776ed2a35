"""The report's rows: what it reads from each stage's artifacts, the numbers ``tables.json`` holds and
every table of ``report.md`` shows."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from hcrmp_data.hints.audit import COLUMNS as AUDIT_COLUMNS
from hcrmp_data.hints.audit import hallucination_audit
from hcrmp_data.hints.cache import OUTCOMES
from hcrmp_data.names import COMPONENTS, METRIC_NAMES

if TYPE_CHECKING:
    from hcrmp_data.store import Artifact


def rollout_rows(rollouts: Sequence[Artifact]) -> list[dict[str, Any]]:
    """One row per rollout: cell, policy, episodes, outcome counts and the seven metrics of its episodes table."""
    from hcrmp_data.sim.metrics import aggregate

    rows = []
    for artifact in rollouts:
        episodes = artifact.table("episodes").to_pylist()
        outcomes: dict[str, int] = {}
        for e in episodes:
            outcomes[e["outcome"]] = outcomes.get(e["outcome"], 0) + 1
        metrics = aggregate([{m: e[m] for m in METRIC_NAMES} for e in episodes])
        rows.append({"artifact": artifact.id, "scenario": episodes[0]["scenario"] if episodes else "",
                     "density": episodes[0]["density"] if episodes else "",
                     "policy": episodes[0]["policy"] if episodes else "", "episodes": len(episodes),
                     "steps": sum(int(e["steps"]) for e in episodes), "outcomes": dict(sorted(outcomes.items())),
                     **{m: float(metrics[m]) for m in METRIC_NAMES}})
    return rows


def hint_rows(rollouts: Sequence[Artifact], hints: Artifact, window_ms: float) -> tuple[list[dict[str, Any]],
                                                                                         dict[str, Any]]:
    """Per rollout cell: hint periods, distinct conditions, coverage, parse, hallucination, latency shares.

    Returns (rows, overall) where overall has the status counts, hallucination kinds and per-class weights.
    """
    import numpy as np

    weight_columns = (*COMPONENTS, *(f"raw_{w}" for w in COMPONENTS))  # anchored, then raw
    table = hints.table("hints", columns=[*AUDIT_COLUMNS, "latency_ms", "scenario_class"])
    every = table.to_pylist()
    by_hash: dict[str, list[dict[str, Any]]] = {}
    for row in every:
        by_hash.setdefault(row["prompt_hash"], []).append(row)
    rows = []
    for artifact in rollouts:
        conds = artifact.table("conditions", columns=["prompt_hash"]).column(0).to_pylist()
        distinct = sorted(set(conds))
        samples = [s for ph in distinct for s in by_hash.get(ph, [])]
        covered = sum(1 for ph in conds if any(s["status"] == "ok" for s in by_hash.get(ph, [])))
        lat = np.array([s["latency_ms"] for s in samples if s["latency_ms"] is not None
                        and math.isfinite(s["latency_ms"])], dtype=float)
        hall = [bool(s["hallucinated"]) for s in samples if s["hallucinated"] is not None]
        episodes = artifact.table("episodes", columns=["scenario", "density"]).to_pylist()
        rows.append({
            "artifact": artifact.id, "scenario": episodes[0]["scenario"] if episodes else "",
            "density": episodes[0]["density"] if episodes else "", "hint_periods": len(conds),
            "distinct_conditions": len(distinct), "samples": len(samples),
            "coverage": covered / len(conds) if conds else float("nan"),
            "parsed_share": sum(s["status"] == "ok" for s in samples) / len(samples) if samples else float("nan"),
            "hallucination_rate": sum(hall) / len(hall) if hall else float("nan"),
            "latency_p50_ms": float(np.percentile(lat, 50)) if len(lat) else float("nan"),
            "latency_p95_ms": float(np.percentile(lat, 95)) if len(lat) else float("nan"),
            "late_share": float((lat > window_ms).mean()) if len(lat) else float("nan"),
        })
    status: dict[str, int] = {}
    kinds: dict[str, int] = {}
    classes: dict[str, dict[str, list[float]]] = {}
    for row in every:
        status[row["status"]] = status.get(row["status"], 0) + 1
        for kind in row["hallucination_kinds"] or ():
            kinds[kind] = kinds.get(kind, 0) + 1
        if row["status"] == "ok" and row["scenario_class"]:
            cls = classes.setdefault(row["scenario_class"], {k: [] for k in weight_columns})
            for key, values in cls.items():
                if row[key] is not None:
                    values.append(float(row[key]))
    weights = {c: {"samples": len(v["safety"]), **{k: float(np.mean(x)) if x else float("nan") for k, x in v.items()}}
               for c, v in sorted(classes.items())}
    flags = [bool(h) for h in table.column("hallucinated").to_pylist() if h is not None]
    overall = {"rows": table.num_rows, "status_counts": dict(sorted(status.items())),
               "hallucination_rate": sum(flags) / len(flags) if flags else float("nan"),
               "hallucination_kinds": dict(sorted(kinds.items())), "weights_by_class": weights,
               "audit": hallucination_audit(every)}
    return rows, overall


def eval_rows(evals: Sequence[Artifact]) -> list[dict[str, Any]]:
    """Every eval artifact's metrics rows (one per method), with the artifact id."""
    rows = []
    for artifact in evals:
        for row in artifact.table("metrics").to_pylist():
            rows.append({**row, "artifact": artifact.id})
    return rows


def scm_rows(checkpoints: Sequence[Artifact]) -> list[dict[str, Any]]:
    """Semantic Cache outcome shares of each hint-reading checkpoint's training lookups."""
    rows = []
    for artifact in checkpoints:
        if "lookups" not in artifact.tables:
            continue
        outcomes = artifact.table("lookups", columns=["outcome"]).column(0).to_pylist()
        n = len(outcomes)
        rows.append({"artifact": artifact.id, "method": artifact.config["method"],
                     "scenario": artifact.config["scenario"], "density": artifact.config["density"],
                     "seed": artifact.config["seed"], "lookups": n,
                     **{o: (outcomes.count(o) / n if n else float("nan")) for o in OUTCOMES}})
    return rows


def top_up_rows(top_ups: Sequence[tuple[str, Artifact]], evals: dict[tuple[str, str], Artifact],
                base_of: dict[str, str]) -> list[dict[str, Any]]:
    """Each top-up stage: the hints it extended, how many missed conditions it added (0: the hints stood as
    they were, no new version), and how many conditions the cell's evaluation still missed."""
    rows = []
    for stage, artifact in top_ups:
        _, scenario, density, *_ = stage.split("/")
        topped = artifact.id != base_of[stage]
        ev = evals.get((scenario, density))
        rows.append({"stage": stage, "base": base_of[stage], "artifact": artifact.id, "topped_up": topped,
                     "new_conditions": int(artifact.summary.get("new_conditions", 0)) if topped else 0,
                     "eval": ev.id if ev is not None else None,
                     "eval_misses": ev.table("misses").num_rows if ev is not None else None})
    return rows
