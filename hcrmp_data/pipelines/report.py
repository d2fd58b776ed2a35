"""The report stage: a Markdown report whose every number is read from the pipeline's artifacts.

It writes a ``report`` artifact (inputs: the KB, every rollout, the hints, checkpoints and evals)
holding ``report.md``, ``tables.json`` (the same numbers, machine-readable) and ``figures/*.png``:
the paper's Table 1 (SR/CR by method x condition x density), Table 2 (the seven metrics in the
safety-critical conditions), Table 3 (the ablation), learning curves and evaluation return
distributions (the paper's Figure 4), the Semantic Cache's outcome shares, hint coverage, and
bird's-eye renders. A table whose stage did not run is left out and said so, never filled otherwise.

Tables 1-3 put the paper's published number next to each of our rows that has one: our method ->
its ``paper_row`` (``rl.methods``; llm-reward's AutoReward iteration from its hints' reflection
round), our scenario/density -> the paper's condition/density names, looked up in the paper's tables
as transcribed in ``paper_results.toml`` (shipped with the package, never computed).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.config import finite_json
from hcrmp_data.hints.cache import OUTCOMES
from hcrmp_data.names import COMPONENTS
from hcrmp_data.pipelines.config import Profile, rate_tag

if TYPE_CHECKING:
    from hcrmp_data.store import Artifact

REPORT_KIND = "report"
FORMAT_VERSION = 1  # report.md + tables.json + figures/
IMPL_VERSION = 3  # bump when the report's tables or figures change for the same inputs (2: the paper's numbers,
# 3: the top-up table)
REPORT_FILE = "report.md"
TABLES_FILE = "tables.json"
METRICS = ("SR", "CR", "AS", "TD", "TS", "SV", "AV")
SAFETY_CRITICAL = ("trilemma", "occluded_pedestrian")  # the paper's Table 2 conditions
ABLATION = ("hcrmp", "hcrmp-no-asr", "hcrmp-no-csa", "hcrmp-no-scm")  # Table 3 rows (ours: + no-scm)
SCM_OUTCOMES = OUTCOMES  # every SemanticCache outcome, in its order
PAPER_FILE = "paper_results.toml"  # the paper's published tables, transcribed (package data of this module)
PAPER_TABLES = ("table1", "table2", "table3")
ITERATION_ROW = " (iter=0 / iter=K)"  # a paper_row whose iteration is the hints' reflection round (llm-reward)
NO_PAPER = "—"  # a cell the paper has no number for
CAVEAT = ("The paper's numbers come from CARLA (Town 2, camera images through ShuffleNetV2) with a live LLM's "
          "hints, at training budgets, episode counts and seeds it does not state; ours come from SUMO with a "
          "vector state and an offline, deterministic surrogate's hints at this profile's budgets. The values "
          "are therefore compared in kind (which method ranks above which, the direction of an ablation), not "
          "expected to match. The paper also counts every non-success as a collision (SR + CR = 100 in all "
          "but two of its cells), while our episodes can also end by timeout or off-road.")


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


def paper_bytes() -> bytes:
    """The shipped ``paper_results.toml`` (its sha256 is part of the report's config, so an edit changes the id)."""
    from importlib.resources import files

    return (files("hcrmp_data.pipelines") / PAPER_FILE).read_bytes()


def load_paper_results() -> dict[str, Any]:
    """The paper's published tables and stated numbers, as transcribed from its LaTeX source."""
    import tomllib

    return tomllib.loads(paper_bytes().decode("utf-8"))


def paper_row(method: str, rounds: Sequence[int] = (0,)) -> str:
    """The paper's row label for our ``method`` ("" when the paper has none).

    ``rl.methods`` names llm-reward's row "AutoReward (iter=0 / iter=K)"; the paper prints one row per
    iteration, so ``rounds`` (the reflection rounds of the evaluated checkpoints' hints) picks it.
    """
    from hcrmp_data.rl.methods import get_method

    row = get_method(method).paper_row
    if row.endswith(ITERATION_ROW):
        return row[: -len(ITERATION_ROW)] + f" (iter={'/'.join(str(r) for r in sorted(set(rounds)))})"
    return row


def paper_index(paper: dict[str, Any]) -> dict[tuple[str, str, str], dict[str, Any]]:
    """Every published cell, keyed by (row label, our scenario, our density); aliases resolved.

    Each value names its table (number, label) and the paper's condition and density as printed, so a
    reader can find it; Table 3 has no condition column, its cell is the one its text names.
    """
    conditions, densities, aliases = paper["conditions"], paper["densities"], paper.get("aliases", {})
    index: dict[tuple[str, str, str], dict[str, Any]] = {}

    def put(table: dict[str, Any], row: str, condition: str, density: str, values: dict[str, Any]) -> None:
        key = (aliases.get(row, row), conditions[condition], densities[density])
        assert key not in index, f"{PAPER_FILE}: {key} published twice"
        index[key] = {"row": key[0], "table": table["number"], "label": table["label"], "printed_row": row,
                      "condition": condition, "density": density,
                      "values": {m: float(values[m]) for m in table["metrics"]}}

    for name in PAPER_TABLES:
        table = paper[name]
        for row, cells in table["rows"].items():
            if "condition" in table:  # Table 3: one cell per row
                put(table, row, table["condition"], table["density"], cells)
                continue
            for condition, by_density in cells.items():
                for density, values in by_density.items():
                    put(table, row, condition, density, values)
    return index


def paper_cell(index: dict[tuple[str, str, str], dict[str, Any]], row: str, scenario: str,
               density: str) -> dict[str, Any]:
    """The paper's numbers for one of our (paper row, scenario, density), or ``{"row", "missing": why}``."""
    if not row:
        return {"row": "", "missing": "the paper has no row for this method"}
    cell = index.get((row, scenario, density))
    if cell is not None:
        return cell
    if not any(key[0] == row for key in index):
        return {"row": row, "missing": f"the paper has no {row} row"}
    return {"row": row, "missing": f"the paper has no {row} number for {scenario}, {density}"}


def reflection_rounds(store: Any, evals: Sequence[Artifact]) -> dict[tuple[str, str], tuple[int, ...]]:
    """(eval id, method) -> the reflection rounds of its checkpoints' hints, for methods with an iteration row."""
    from hcrmp_data.rl.methods import get_method

    out: dict[tuple[str, str], tuple[int, ...]] = {}
    for artifact in evals:
        pairs = artifact.table("episodes", columns=["method", "checkpoint"]).to_pylist()
        by_method: dict[str, set[int]] = {}
        for method, checkpoint in sorted({(p["method"], p["checkpoint"]) for p in pairs}):
            if not get_method(method).paper_row.endswith(ITERATION_ROW):
                continue
            hints = [i for i in store.open(checkpoint).inputs if i.startswith("hints-")]
            found = {int((store.open(h).config.get("reflection") or {}).get("round", 0)) for h in hints}
            by_method.setdefault(method, set()).update(found or {0})
        out.update({(artifact.id, m): tuple(sorted(r)) for m, r in by_method.items()})
    return out


def with_paper(rows: Sequence[dict[str, Any]], paper: dict[str, Any],
               rounds: dict[tuple[str, str], tuple[int, ...]] | None = None) -> list[dict[str, Any]]:
    """Eval metrics rows, each with ``paper``: the published cell of its method, condition and density."""
    index = paper_index(paper)
    rounds = rounds or {}
    return [{**r, "paper": paper_cell(index, paper_row(r["method"], rounds.get((r.get("artifact", ""), r["method"]),
                                                                                  (0,))),
                                      r["scenario"], r["density"])} for r in rows]


def claim_rows(paper: dict[str, Any], rows: Sequence[dict[str, Any]],
               hallucination_rate: float | None) -> list[dict[str, Any]]:
    """The paper's stated numbers, each with ours where we have its counterpart.

    A number that is a mean of table cells gets our mean over the same cells (rows from ``with_paper``)
    when every one was evaluated; the LLM's non-hallucination rate gets 100 minus our hints' share.
    """
    conditions, densities = paper["conditions"], paper["densities"]
    out = []
    for claim in paper["claims"]:
        ours: float | None = None
        if claim["cells"]:
            cells = [(conditions[c], densities[d]) for c, d in claim["cells"]]
            mine = {(r["scenario"], r["density"]): r for r in rows if r["paper"]["row"] == claim["row"]}
            found = [mine[c][claim["metric"]] for c in cells if c in mine]
            if len(found) == len(cells):
                ours = sum(found) / len(found)
                note = f"mean over the same {len(cells)} cells"
            else:
                note = f"{len(found)} of the {len(cells)} cells evaluated"
        elif (claim["metric"] == "non-hallucination rate" and hallucination_rate is not None
              and math.isfinite(hallucination_rate)):
            ours = 100.0 * (1.0 - hallucination_rate)
            note = "100 minus the hallucinated share of the hints artifact's responses (see Hints)"
        else:
            note = claim.get("note", "no counterpart")
        out.append({"text": claim["text"], "paper": float(claim["value"]), "unit": claim["unit"], "ours": ours,
                    "note": note})
    return out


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

    weight_columns = (*COMPONENTS, *(f"raw_{w}" for w in COMPONENTS))  # anchored, then raw
    table = hints.table("hints", columns=["prompt_hash", "status", "hallucinated", "hallucination_kinds",
                                          "latency_ms", "scenario_class", *weight_columns])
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
            cls = classes.setdefault(row["scenario_class"], {k: [] for k in weight_columns})
            for key, values in cls.items():
                if row[key] is not None:
                    values.append(float(row[key]))
    weights = {c: {"samples": len(v["safety"]), **{k: float(np.mean(x)) if x else float("nan") for k, x in v.items()}}
               for c, v in sorted(classes.items())}
    flags = [bool(h) for h in table.column("hallucinated").to_pylist() if h is not None]
    overall = {"rows": table.num_rows, "status_counts": dict(sorted(status.items())),
               "hallucination_rate": sum(flags) / len(flags) if flags else float("nan"),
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
                     **{o: (outcomes.count(o) / n if n else float("nan")) for o in SCM_OUTCOMES}})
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


def _curves_png(checkpoints: Sequence[tuple[str, Artifact]], path: Path, dpi: int) -> None:
    """Mean episode return per update against env steps, one line per checkpoint (by stage), one panel per cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = sorted({(a.config["scenario"], a.config["density"]) for _, a in checkpoints})
    fig, axes = plt.subplots(1, len(cells), figsize=(5.5 * len(cells), 3.6), constrained_layout=True, squeeze=False)
    methods = sorted({a.config["method"] for _, a in checkpoints})
    colors = {m: plt.get_cmap("tab10")(i % 10) for i, m in enumerate(methods)}
    for ax, (scenario, density) in zip(axes[0], cells, strict=True):
        for stage, artifact in checkpoints:
            if (artifact.config["scenario"], artifact.config["density"]) != (scenario, density):
                continue
            parts = stage.split("/")  # train/<method>/<scenario>/<density>/seed<N>[/rate-R]
            label = "/".join([parts[1], *parts[4:]])
            curve = artifact.table("curve", columns=["env_steps", "mean_return"]).to_pylist()
            xs = [r["env_steps"] for r in curve if r["mean_return"] is not None and math.isfinite(r["mean_return"])]
            ys = [r["mean_return"] for r in curve if r["mean_return"] is not None and math.isfinite(r["mean_return"])]
            ax.plot(xs, ys, marker="o", markersize=2, color=colors[artifact.config["method"]],
                    label=label)
        ax.set_title(f"{scenario}, {density}", fontsize=9)
        ax.set_xlabel("env steps")
        ax.set_ylabel("mean episode return")
        ax.legend(fontsize=6, ncol=2)
    fig.savefig(path, dpi=dpi, format="png", metadata={"Software": None})
    plt.close(fig)


def _returns_png(evals: Sequence[Artifact], path: Path, dpi: int) -> None:
    """Distribution of evaluation episode returns per method (the paper's Figure 4), one panel per eval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(evals), figsize=(5.5 * len(evals), 3.6), constrained_layout=True, squeeze=False)
    for ax, artifact in zip(axes[0], evals, strict=True):
        episodes = artifact.table("episodes", columns=["method", "return"]).to_pylist()
        methods = sorted({e["method"] for e in episodes})
        data = [[e["return"] for e in episodes if e["method"] == m] for m in methods]
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(methods) + 1), methods, rotation=30, ha="right", fontsize=7)
        ax.set_ylabel("episode return")
        ax.set_title(f"{artifact.config['scenario']}, {artifact.config['density']} ({artifact.id})", fontsize=8)
    fig.savefig(path, dpi=dpi, format="png", metadata={"Software": None})
    plt.close(fig)


def _sweep_png(rows: Sequence[dict[str, Any]], path: Path, dpi: int) -> None:
    """SR and CR against the surrogate's hallucination rate, one line per method and evaluated cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    keys = sorted({(r["method"], r["scenario"], r["density"]) for r in rows})
    for ax, metric in zip(axes, ("SR", "CR"), strict=True):
        for method, scenario, density in keys:
            key = (method, scenario, density)
            mine = sorted((r for r in rows if (r["method"], r["scenario"], r["density"]) == key),
                          key=lambda r: r["rate"])
            low = [r[metric] - r[f"{metric}_lo"] for r in mine]
            high = [r[f"{metric}_hi"] - r[metric] for r in mine]
            ax.errorbar([r["rate"] for r in mine], [r[metric] for r in mine], yerr=[low, high],
                        marker="o", capsize=3, label=f"{method} ({scenario}, {density})")
        ax.axvline(0.4205, color="#888888", linestyle=":", linewidth=0.8)
        ax.set_xlabel("surrogate hallucination rate (dotted: the paper's measured 0.42)")
        ax.set_ylabel(f"{metric} (%)")
        ax.set_ylim(-5, 105)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=dpi, format="png", metadata={"Software": None})
    plt.close(fig)


def _sweep_markdown(rows: Sequence[dict[str, Any]]) -> list[str]:
    rates = sorted({r["rate"] for r in rows})
    keys = sorted({(r["method"], r["scenario"], r["density"]) for r in rows})
    by = {(r["method"], r["scenario"], r["density"], r["rate"]): r for r in rows}
    out = ["## Hallucination sweep", "",
           "SR / CR in % by the surrogate's hallucination rate (each rate: its own hints, training runs of the "
           "hint-reading methods and evaluation; methods that read no hints are the same checkpoints at every rate). "
           "Eval artifacts: " + ", ".join(f"`{a}`" for a in sorted({r["artifact"] for r in rows})) + ".", ""]
    out += _md_table(["method", "cell", *(f"rate {r:g}" for r in rates)], [
        (m, f"{sc}, {d}", *((f"{_fmt(by[(m, sc, d, r)]['SR'], 1)} / {_fmt(by[(m, sc, d, r)]['CR'], 1)}"
                             if (m, sc, d, r) in by else "-") for r in rates)) for m, sc, d in keys])
    return [*out, ""]


def _ci(row: dict[str, Any], m: str) -> str:
    return f"{_fmt(row[m], 1)} [{_fmt(row[m + '_lo'], 1)}, {_fmt(row[m + '_hi'], 1)}]"


def _method_label(row: dict[str, Any]) -> str:
    paper = row.get("paper", {}).get("row") or row.get("paper_row")
    return f"{row['method']}" + (f" ({paper})" if paper else "")


def _paper_fmt(row: dict[str, Any], metrics: Sequence[str], sep: str = " / ") -> str:
    """The paper's numbers of ``row``'s cell as ``a / b (Tn)``, or the no-number mark; ``-`` for a metric the
    cell's table lacks (Table 1 has SR and CR only)."""
    cell = row.get("paper", {})
    if "values" not in cell:
        return NO_PAPER
    values = cell["values"]
    return sep.join(_fmt(values.get(m), 1 if m in ("SR", "CR") else 2) for m in metrics) + f" (T{cell['table']})"


def _paper_markdown(paper: dict[str, Any]) -> list[str]:
    return ["## The paper's numbers", "", CAVEAT, "",
           f"*paper* columns and rows: the number the paper publishes for the same method (its row in parentheses "
           f"after ours), condition and density, with the table it is from (T1: Table 1 `{paper['table1']['label']}`,"
           f" conventional conditions; T2: Table 2 `{paper['table2']['label']}`, safety-critical conditions; T3: "
           f"Table 3 `{paper['table3']['label']}`, the ablation, medium-density trilemma); {NO_PAPER} where the paper "
           f"has none. Transcribed from the paper's LaTeX source into `hcrmp_data/pipelines/{PAPER_FILE}` "
           "(`paper` in tables.json).", ""]


def _claims_markdown(claims: list[dict[str, Any]]) -> list[str]:
    out = ["## The paper's stated numbers", "", "Numbers the paper states in its text, and ours where we have the "
           "counterpart (same caveat as above).", ""]
    out += _md_table(["the paper says", "paper", "ours", "how ours is computed"], [
        (c["text"], f"{c['paper']:g} {c['unit']}", NO_PAPER if c["ours"] is None else
         f"{_fmt(c['ours'], 1 if c['unit'] == '%' else 2)} {c['unit']}", c["note"]) for c in claims])
    return [*out, ""]


def _eval_markdown(rows: list[dict[str, Any]], scm: list[dict[str, Any]], profile: Profile,
                   paper: dict[str, Any] | None = None, claims: Sequence[dict[str, Any]] = ()) -> list[str]:
    out: list[str] = []
    cells = sorted({(r["scenario"], r["density"]) for r in rows})
    methods = sorted({r["method"] for r in rows})
    by = {(r["method"], r["scenario"], r["density"]): r for r in rows}
    level = f"{profile.eval.confidence * 100:.0f}%"
    names = ", ".join(f"`{a}`" for a in sorted({r["artifact"] for r in rows}))
    out += ["## Table 1: success and collision rates by method, condition and density", "",
            "SR / CR in % of evaluation episodes (fixed seeds, the same for every method), mean over training seeds "
            f"and episodes; eval artifacts: {names}. *paper*: the published SR / CR of the same row and cell.", ""]
    label = {r["method"]: _method_label(r) for r in rows}
    out += _md_table(["method (paper row)", *(h for sc, d in cells for h in (f"{sc}, {d}: SR / CR", "paper"))], [
        (label[m],
         *(c for sc, d in cells for c in (
             (f"{_fmt(by[(m, sc, d)]['SR'], 1)} / {_fmt(by[(m, sc, d)]['CR'], 1)}", _paper_fmt(by[(m, sc, d)],
                                                                                                  ("SR", "CR")))
             if (m, sc, d) in by else ("-", NO_PAPER)))) for m in methods])
    out += [""]
    critical = [c for c in cells if c[0] in SAFETY_CRITICAL]
    if critical:
        out += ["## Table 2: the seven metrics in the safety-critical conditions", "",
                f"Mean [{level} CI] (bootstrap over training seeds, then episodes). SR, CR in %; AS m/s, TD m, TS s, "
                "SV m/s, AV m/s^2. Under each of our rows, *paper*: the published numbers of its row in the same "
                "condition and density.", ""]
        for sc, d in critical:
            cell_rows = [by[(m, sc, d)] for m in methods if (m, sc, d) in by]
            out += [f"**{sc}, {d} density** (`{cell_rows[0]['artifact']}`; {cell_rows[0]['seeds']} seed(s) x "
                    f"{cell_rows[0]['episodes']} episodes)", ""]
            table_rows: list[tuple[Any, ...]] = []
            for r in cell_rows:
                table_rows.append((_method_label(r), *(_ci(r, m) for m in METRICS)))
                cell = r.get("paper", {})
                if "values" in cell:
                    table_rows.append((f"↳ paper: {cell['row']} (T{cell['table']})",
                                       *(_fmt(cell["values"][m], 1 if m in ("SR", "CR") else 2) for m in METRICS)))
                else:
                    table_rows.append((f"↳ paper: {NO_PAPER} ({cell.get('missing', 'not looked up')})",
                                       *(NO_PAPER for _ in METRICS)))
            out += _md_table(["method (paper row)", *METRICS], table_rows)
            out += [""]
    else:
        out += ["## Table 2: not filled", "", f"No evaluated cell is safety-critical ({', '.join(SAFETY_CRITICAL)}).",
                ""]
    ablation = [m for m in ABLATION if m in methods]
    if len(ablation) > 1:
        out += ["## Table 3: ablation", "", "SR / CR in %, AS in m/s, per evaluated cell. *paper*: the published "
                "SR / CR / AS; the paper's ablation (T3) is in the medium-density trilemma only and has no "
                "full-HCRMP row (hcrmp's is Table 2's) and no SCM row.", ""]
        metrics3 = ("SR", "CR", "AS")
        table3 = [(label[m],
                   *(c for sc, d in cells for c in (
                       (f"{_fmt(by[(m, sc, d)]['SR'], 1)} / {_fmt(by[(m, sc, d)]['CR'], 1)} / "
                        f"{_fmt(by[(m, sc, d)]['AS'], 2)}", _paper_fmt(by[(m, sc, d)], metrics3))
                       if (m, sc, d) in by else ("-", NO_PAPER))))
                  for m in ablation]
        if paper is not None:  # the paper's ablation rows no method of ours reproduces (its "HCRMP w/ ASR")
            ours = {paper_row(m) for m in ABLATION}
            t3 = paper["table3"]
            where = (paper["conditions"][t3["condition"]], paper["densities"][t3["density"]])
            for row, values in t3["rows"].items():
                if row not in ours and where in cells:
                    table3.append((f"{NO_PAPER} (paper only: {row})", *(c for cell in cells for c in (
                        ("-", " / ".join(_fmt(float(values[m]), 1 if m != "AS" else 2) for m in metrics3) + " (T3)")
                        if cell == where else ("-", NO_PAPER)))))
        out += _md_table(["method (paper row)", *(h for sc, d in cells for h in (f"{sc}, {d}: SR / CR / AS",
                                                                                "paper"))], table3)
        out += [""]
    else:
        out += ["## Table 3: not filled", "", f"The profile trains fewer than two of {', '.join(ABLATION)}.", ""]
    if claims:
        out += _claims_markdown(list(claims))
    if scm:
        out += ["## Semantic Cache outcomes during training", "",
                "Share of each hint-reading run's lookups by outcome (from its checkpoint's lookups table).", ""]
        out += _md_table(["method", "cell", "seed", "lookups", *SCM_OUTCOMES, "checkpoint"], [
            (r["method"], f"{r['scenario']} / {r['density']}", r["seed"], r["lookups"],
             *(_fmt(100 * r[o], 1) for o in SCM_OUTCOMES), f"`{r['artifact']}`") for r in scm])
        out += [""]
    return out


def _markdown(profile: Profile, stages: dict[str, str], kb: Artifact | None, rollout_table: list[dict[str, Any]],
              hints: Artifact | None, hint_table: list[dict[str, Any]], overall: dict[str, Any],
              evaluated: list[dict[str, Any]], scm: list[dict[str, Any]], figures: list[tuple[str, str]],
              swept: list[dict[str, Any]], main_rate: float | None, paper: dict[str, Any] | None = None,
              claims: list[dict[str, Any]] | None = None, top_ups: list[dict[str, Any]] | None = None) -> str:
    out = [f"# hcrmp-data report: profile `{profile.name}`", ""]
    if profile.pipeline.description:
        out += [profile.pipeline.description, ""]
    out += ["Every number below is read from the artifacts named next to it; `hcrmp-data show ID` prints any of "
            "them, `hcrmp-data verify` rechecks their hashes.", ""]
    out += ["## Artifacts", ""]
    out += _md_table(["stage", "artifact"], [(stage, f"`{aid}`") for stage, aid in stages.items()])
    out += [""]
    if evaluated:
        if main_rate is not None:
            out += [f"Tables 1-3 below are at the sweep's hallucination rate {main_rate:g} (stages ending in "
                    f"`{rate_tag(main_rate)}`).", ""]
        if paper is not None:
            out += _paper_markdown(paper)
        out += _eval_markdown(evaluated, scm, profile, paper, claims or [])
        if top_ups:
            out += ["## Top-up: the conditions training missed, answered before evaluation", "",
                    "Per training cell, the hints each hint-reading run replayed get the conditions those runs missed "
                    "(`gen-hints --top-up`); the cell's evaluation replays the new version. 0 new conditions: nothing "
                    "was missed and the hints stand as they were.", ""]
            out += _md_table(["stage", "hints replayed in training", "evaluation replays", "new conditions",
                              "conditions evaluation still missed"], [
                (r["stage"], f"`{r['base']}`", f"`{r['artifact']}`", r["new_conditions"],
                 "-" if r["eval_misses"] is None else r["eval_misses"]) for r in top_ups])
            out += [""]
    if swept:
        out += _sweep_markdown(swept)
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
        out += _md_table(["class", "samples", *(f"raw {w}" for w in COMPONENTS), *COMPONENTS], [
            (c, v["samples"], *(_fmt(v[f"raw_{w}"], 3) for w in COMPONENTS), *(_fmt(v[w], 3) for w in COMPONENTS))
            for c, v in overall["weights_by_class"].items()])
        out += [""]
    if figures:
        out += ["## Figures", ""]
        out += [f"![{caption}]({rel})\n\n*{caption}*\n" for rel, caption in figures]
    out += ["## Not in this report yet", ""]
    if not evaluated:
        out += ["- Tables 1-3, learning curves and return distributions: this profile runs no train/eval stages."]
    if "top-up" not in profile.pipeline.stages:
        out += ["- The top-up from training's misses: this profile has no `top-up` stage."]
    if not swept:
        out += ["- The hallucination sweep: this profile has no `[sweep]` (see `pipelines/hallucination.toml`)."]
    out += [""]
    return "\n".join(out)


def build_report(home: str | Path, profile: Profile, stages: dict[str, str]) -> tuple[Artifact, bool]:
    """Write (or find) the report artifact of a run's stage artifacts (``{stage: id}`` in run order)."""
    from hcrmp_data.export.render import render_episode
    from hcrmp_data.store import ArtifactSpec, Store

    store = Store(home)
    arts = {stage: store.open(aid) for stage, aid in stages.items()}
    kb_art = arts.get("build-kb")
    rollout_arts = [a for s, a in arts.items() if s.startswith("rollout/")]
    hint_arts = [a for s, a in arts.items() if s.startswith("gen-hints")]
    hints_art = hint_arts[0] if hint_arts else None
    checkpoint_stages = [(s, a) for s, a in arts.items() if s.startswith("train/")]
    checkpoint_arts = [a for _, a in checkpoint_stages]
    eval_rate = {name: rate for name, _, rate in profile.eval_stages()}
    rates = profile.sweep.hallucination_rates
    # Tables 1-3 at one rate: the profile's own surrogate rate, or the sweep rate closest to it
    main = min(rates, key=lambda r: abs(r - profile.hints.surrogate.rate)) if rates else None
    eval_arts = [a for s, a in arts.items() if s.startswith("eval/") and eval_rate.get(s) == main]
    sweep_arts = [(eval_rate[s], a) for s, a in arts.items() if s.startswith("eval/") and rates]
    top_up_arts = [(s, a) for s, a in arts.items() if s.startswith("top-up/") and (not rates or s.endswith(
        rate_tag(main)))]
    top_up_bases = {name: stages[variant.stage] for name, _, variant in profile.top_up_stages()
                    if variant.stage in stages}
    top_up_arts = [(s, a) for s, a in top_up_arts if s in top_up_bases]
    paper = load_paper_results()
    config = {"profile": profile.name, "description": profile.pipeline.description,
              "report": dataclasses.asdict(profile.report), "stages": list(stages),
              "paper_results": {"file": PAPER_FILE, "sha256": hashlib.sha256(paper_bytes()).hexdigest()}}
    spec = ArtifactSpec(kind=REPORT_KIND, format_version=FORMAT_VERSION, impl_version=IMPL_VERSION, config=config,
                        inputs=tuple(a.id for a in arts.values()), determinism="platform")

    def fill(writer: Any) -> None:
        rollout_table = rollout_rows(rollout_arts)
        hint_table, overall = hint_rows(rollout_arts, hints_art, profile.report.window_ms) if hints_art else ([], {})
        evaluated = with_paper(eval_rows(eval_arts), paper, reflection_rounds(store, eval_arts))
        claims = claim_rows(paper, evaluated, overall.get("hallucination_rate")) if evaluated else []
        swept = [{**row, "rate": rate} for rate, art in sweep_arts for row in eval_rows([art])]
        scm = scm_rows(checkpoint_arts)
        main_evals = {(a.config["scenario"], a.config["density"]): a for a in eval_arts}
        top_ups = top_up_rows(top_up_arts, main_evals, top_up_bases)
        figures: list[tuple[str, str]] = []
        if swept:
            _sweep_png(swept, writer.path("figures/hallucination_sweep.png"), profile.report.dpi)
            figures.append(("figures/hallucination_sweep.png", "SR and CR against the surrogate's hallucination "
                            "rate (bootstrap CIs)"))
        if checkpoint_arts:
            _curves_png(checkpoint_stages, writer.path("figures/learning_curves.png"), profile.report.dpi)
            figures.append(("figures/learning_curves.png", "learning curves: mean episode return per PPO update "
                            "(from each checkpoint's curve table)"))
        if eval_arts:
            _returns_png(eval_arts, writer.path("figures/eval_returns.png"), profile.report.dpi)
            figures.append(("figures/eval_returns.png", "evaluation episode returns by method (Figure 4's "
                            "reward distributions)"))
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
        text = _markdown(profile, stages, kb_art, rollout_table, hints_art, hint_table, overall, evaluated, scm,
                         figures, swept, main, paper, claims, top_ups)
        writer.write_bytes(REPORT_FILE, text.encode("utf-8"))
        tables = {"profile": profile.name, "stages": stages, "rollouts": rollout_table, "hints": hint_table,
                  "hints_overall": overall, "eval": evaluated, "scm": scm, "sweep": swept, "top_up": top_ups,
                  "paper": {"title": paper["title"], "source": paper["source"], "file": PAPER_FILE,
                            "sha256": config["paper_results"]["sha256"], "claims": claims}}
        writer.write_json(TABLES_FILE, finite_json(tables))
        writer.set_summary({"profile": profile.name, "stages": len(stages), "figures": len(figures),
                            "methods": sorted({r["method"] for r in evaluated})})

    return store.build(spec, fill)
