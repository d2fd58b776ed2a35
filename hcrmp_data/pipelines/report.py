"""The report stage: a Markdown report whose every number is read from the pipeline's artifacts.

It writes a ``report`` artifact (inputs: the KB, every rollout, the hints) holding ``report.md``,
``tables.json`` (the same numbers, machine-readable) and ``figures/*.png`` (bird's-eye renders of
rollout episodes, the hint weight distributions). Tables that need stages this build cannot run yet
(the paper's Tables 1-3 need train and eval) are named as pending, never filled with other numbers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.pipelines.config import PENDING_STAGES, Profile

if TYPE_CHECKING:
    from hcrmp_data.store import Artifact

REPORT_KIND = "report"
FORMAT_VERSION = 1  # report.md + tables.json + figures/
IMPL_VERSION = 1  # bump when the report's tables or figures change for the same inputs
REPORT_FILE = "report.md"
TABLES_FILE = "tables.json"
METRICS = ("SR", "CR", "AS", "TD", "TS", "SV", "AV")
WEIGHTS = ("safety", "efficiency", "comfort")


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _fmt(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def rollout_rows(rollouts: Sequence[Artifact]) -> list[dict[str, Any]]:
    """One row per rollout: cell, policy, episodes, outcome counts and the seven metrics of its episodes table."""
    from hcrmp_data.sim.metrics import aggregate

    rows = []
    for artifact in rollouts:
        episodes = artifact.table("episodes").to_pylist()
        outcomes: dict[str, int] = {}
        for e in episodes:
            outcomes[e["outcome"]] = outcomes.get(e["outcome"], 0) + 1
        metrics = aggregate([{m: e[m] for m in METRICS} for e in episodes])
        rows.append({"artifact": artifact.id, "scenario": episodes[0]["scenario"] if episodes else "",
                     "density": episodes[0]["density"] if episodes else "",
                     "policy": episodes[0]["policy"] if episodes else "", "episodes": len(episodes),
                     "steps": sum(int(e["steps"]) for e in episodes), "outcomes": dict(sorted(outcomes.items())),
                     **{m: float(metrics[m]) for m in METRICS}})
    return rows


def hint_rows(rollouts: Sequence[Artifact], hints: Artifact, window_ms: float) -> tuple[list[dict[str, Any]],
                                                                                         dict[str, Any]]:
    """Per rollout cell: hint periods, distinct conditions, coverage, parse, hallucination, latency shares.

    Returns (rows, overall) where overall has the status counts, hallucination kinds and per-class weights.
    """
    import numpy as np

    table = hints.table("hints", columns=["prompt_hash", "status", "hallucinated", "hallucination_kinds",
                                          "latency_ms", "scenario_class", *WEIGHTS, *(f"raw_{w}" for w in WEIGHTS)])
    by_hash: dict[str, list[dict[str, Any]]] = {}
    for row in table.to_pylist():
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
    for row in table.to_pylist():
        status[row["status"]] = status.get(row["status"], 0) + 1
        for kind in row["hallucination_kinds"] or ():
            kinds[kind] = kinds.get(kind, 0) + 1
        if row["status"] == "ok" and row["scenario_class"]:
            cls = classes.setdefault(row["scenario_class"], {k: [] for k in (*WEIGHTS, *(f"raw_{w}" for w in WEIGHTS))})
            for key, values in cls.items():
                if row[key] is not None:
                    values.append(float(row[key]))
    weights = {c: {"samples": len(v["safety"]), **{k: float(np.mean(x)) if x else float("nan") for k, x in v.items()}}
               for c, v in sorted(classes.items())}
    overall = {"rows": table.num_rows, "status_counts": dict(sorted(status.items())),
               "hallucination_kinds": dict(sorted(kinds.items())), "weights_by_class": weights}
    return rows, overall


def _weights_png(hints: Artifact, path: Path, dpi: int) -> None:
    """Raw vs anchored safety weight per hinted scenario class (how CSA anchoring moves the LLM's weights)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = hints.table("hints", columns=["status", "scenario_class", "safety", "raw_safety"]).to_pylist()
    ok = [r for r in table if r["status"] == "ok" and r["scenario_class"] and r["safety"] is not None]
    classes = sorted({r["scenario_class"] for r in ok})
    fig, ax = plt.subplots(figsize=(8, 3.4), constrained_layout=True)
    raw = [[r["raw_safety"] for r in ok if r["scenario_class"] == c and r["raw_safety"] is not None] for c in classes]
    anchored = [[r["safety"] for r in ok if r["scenario_class"] == c] for c in classes]
    pos = list(range(len(classes)))
    if classes:
        ax.boxplot(raw, positions=[p - 0.18 for p in pos], widths=0.3, patch_artist=True,
                   boxprops={"facecolor": "#c6dbef"}, medianprops={"color": "black"}, showfliers=False)
        ax.boxplot(anchored, positions=[p + 0.18 for p in pos], widths=0.3, patch_artist=True,
                   boxprops={"facecolor": "#fd8d3c"}, medianprops={"color": "black"}, showfliers=False)
    ax.set_xticks(pos, classes, fontsize=8)
    ax.set_ylabel("safety weight")
    ax.set_ylim(0, 1)
    ax.set_title(f"{hints.id}: LLM safety weight (blue: raw, orange: anchored to KB priors)", fontsize=9)
    fig.savefig(path, dpi=dpi, format="png", metadata={"Software": None})
    plt.close(fig)


def _markdown(profile: Profile, kb: Artifact | None, rollout_table: list[dict[str, Any]], hints: Artifact | None,
              hint_table: list[dict[str, Any]], overall: dict[str, Any], figures: list[tuple[str, str]]) -> str:
    out = [f"# hcrmp-data report: profile `{profile.name}`", ""]
    if profile.pipeline.description:
        out += [profile.pipeline.description, ""]
    out += ["Every number below is read from the artifacts named next to it; `hcrmp-data show ID` prints any of "
            "them, `hcrmp-data verify` rechecks their hashes.", ""]
    out += ["## Artifacts", ""]
    arts = ([("build-kb", kb)] if kb else []) + [(f"rollout/{r['scenario']}/{r['density']}", r["artifact"])
                                                 for r in rollout_table] + ([("gen-hints", hints)] if hints else [])
    out += _md_table(["stage", "artifact"], [(s, f"`{a if isinstance(a, str) else a.id}`") for s, a in arts])
    out += [""]
    if kb is not None:
        s = kb.summary
        out += ["## Knowledge base", "", f"`{kb.id}`: {kb.table('passages').num_rows} passages, embedder "
                f"`{s.get('embedder', kb.config.get('embedder'))}`, dimension {kb.config.get('dim')}.", ""]
    if rollout_table:
        out += ["## Rollouts: the behaviour data the hints are generated from", "",
                "SR and CR in % of episodes; AS mean speed (m/s), TD distance (m), TS duration (s), SV speed std "
                "(m/s), AV longitudinal acceleration std (m/s^2), means over episodes.", ""]
        out += _md_table(["scenario", "density", "policy", "episodes", *METRICS, "artifact"], [
            (r["scenario"], r["density"], r["policy"], r["episodes"], _fmt(r["SR"], 1), _fmt(r["CR"], 1),
             *(_fmt(r[m]) for m in METRICS[2:]), f"`{r['artifact']}`") for r in rollout_table])
        out += [""]
    if hints is not None:
        out += ["## Hints: coverage, parsing, hallucination, latency", "",
                f"From `{hints.id}` ({overall['rows']} sampled responses). *Coverage*: share of the rollout's hint "
                "periods whose condition has at least one parsed hint. *Late*: share of responses slower than the "
                f"{profile.report.window_ms:.0f} ms window, which the Semantic Cache answers from its fallback "
                "instead.", ""]
        out += _md_table(["scenario", "density", "hint periods", "distinct conditions", "samples", "coverage %",
                          "parsed %", "hallucinated %", "latency p50 ms", "p95 ms", "late %"], [
            (r["scenario"], r["density"], r["hint_periods"], r["distinct_conditions"], r["samples"],
             _fmt(100 * r["coverage"], 1), _fmt(100 * r["parsed_share"], 1), _fmt(100 * r["hallucination_rate"], 1),
             _fmt(r["latency_p50_ms"], 0), _fmt(r["latency_p95_ms"], 0), _fmt(100 * r["late_share"], 1))
            for r in hint_table])
        out += ["", "Parse status and hallucination kinds over all responses:", ""]
        out += _md_table(["status", "responses"], sorted(overall["status_counts"].items()))
        if overall["hallucination_kinds"]:
            out += [""]
            out += _md_table(["hallucination kind", "responses"], sorted(overall["hallucination_kinds"].items()))
        out += ["", "Mean reward weights by hinted scenario class, raw (the response) and anchored (CSA, to the "
                "retrieved passages' priors):", ""]
        out += _md_table(["class", "samples", *(f"raw {w}" for w in WEIGHTS), *WEIGHTS], [
            (c, v["samples"], *(_fmt(v[f"raw_{w}"], 3) for w in WEIGHTS), *(_fmt(v[w], 3) for w in WEIGHTS))
            for c, v in overall["weights_by_class"].items()])
        out += [""]
    if figures:
        out += ["## Figures", ""]
        out += [f"![{caption}]({rel})\n\n*{caption}*\n" for rel, caption in figures]
    out += ["## Not in this report yet", ""]
    out += [f"- Paper Tables 1-3 (SR/CR by method x condition x density, the seven metrics, the ablation), "
            f"learning curves and reward distributions (Figure 4), the hallucination sweep: they need the "
            f"train and eval stages; {PENDING_STAGES['train']}.", ""]
    return "\n".join(out)


def build_report(home: str | Path, profile: Profile, kb: str | None, rollouts: Sequence[str],
                 hints: str | None) -> tuple[Artifact, bool]:
    """Write (or find) the report artifact of these inputs."""
    from hcrmp_data.export.render import render_episode
    from hcrmp_data.store import ArtifactSpec, Store

    store = Store(home)
    kb_art = store.open(kb) if kb else None
    rollout_arts = [store.open(r) for r in rollouts]
    hints_art = store.open(hints) if hints else None
    inputs = tuple(a.id for a in ([kb_art] if kb_art else []) + rollout_arts + ([hints_art] if hints_art else []))
    config = {"profile": profile.name, "description": profile.pipeline.description,
              "report": dataclasses.asdict(profile.report)}
    spec = ArtifactSpec(kind=REPORT_KIND, format_version=FORMAT_VERSION, impl_version=IMPL_VERSION, config=config,
                        inputs=inputs, determinism="platform")

    def fill(writer: Any) -> None:
        rollout_table = rollout_rows(rollout_arts)
        hint_table, overall = hint_rows(rollout_arts, hints_art, profile.report.window_ms) if hints_art else ([], {})
        figures: list[tuple[str, str]] = []
        for art, row in zip(rollout_arts, rollout_table, strict=True):
            for episode in range(min(profile.report.renders, row["episodes"])):
                rel = f"figures/{row['scenario']}-{row['density']}-ep{episode}.png"
                render_episode(home, art.id, episode, writer.path(rel), hints=hints_art.id if hints_art else None,
                               dpi=profile.report.dpi)
                figures.append((rel, f"{row['scenario']}, {row['density']} density, episode {episode} of "
                                     f"{art.id} (bird's-eye)"))
        if hints_art is not None:
            _weights_png(hints_art, writer.path("figures/hint_weights.png"), profile.report.dpi)
            figures.append(("figures/hint_weights.png", f"safety weights of {hints_art.id} by scenario class"))
        text = _markdown(profile, kb_art, rollout_table, hints_art, hint_table, overall, figures)
        writer.write_bytes(REPORT_FILE, text.encode("utf-8"))
        writer.write_json(TABLES_FILE, _finite({"profile": profile.name, "rollouts": rollout_table,
                                                "hints": hint_table, "hints_overall": overall}))
        writer.set_summary({"profile": profile.name, "rollouts": len(rollout_arts), "figures": len(figures),
                            "pending": sorted(PENDING_STAGES)})

    return store.build(spec, fill)
