"""The report's Markdown: table and number formatting, and the sections that show our numbers alone.

The sections beside the paper's numbers (Tables 1-3, its stated numbers) are in ``paper_results``;
``report`` puts every section in order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from hcrmp_data.hints.cache import OUTCOMES
from hcrmp_data.names import COMPONENTS, METRIC_NAMES

if TYPE_CHECKING:
    from hcrmp_data.store import Artifact


def fmt(value: Any, digits: int = 2) -> str:
    """A table cell: ``-`` for a number a stage could not give (None, NaN), floats at ``digits`` places."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    """A Markdown table's lines, header and separator first."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def sweep_markdown(rows: Sequence[dict[str, Any]]) -> list[str]:
    """SR / CR of every method and cell at each hallucination rate of the sweep."""
    rates = sorted({r["rate"] for r in rows})
    keys = sorted({(r["method"], r["scenario"], r["density"]) for r in rows})
    by = {(r["method"], r["scenario"], r["density"], r["rate"]): r for r in rows}
    out = ["## Hallucination sweep", "",
           "SR / CR in % by the surrogate's hallucination rate (each rate: its own hints, training runs of the "
           "hint-reading methods and evaluation; methods that read no hints are the same checkpoints at every rate). "
           "Eval artifacts: " + ", ".join(f"`{a}`" for a in sorted({r["artifact"] for r in rows})) + ".", ""]
    out += md_table(["method", "cell", *(f"rate {r:g}" for r in rates)], [
        (m, f"{sc}, {d}", *((f"{fmt(by[(m, sc, d, r)]['SR'], 1)} / {fmt(by[(m, sc, d, r)]['CR'], 1)}"
                             if (m, sc, d, r) in by else "-") for r in rates)) for m, sc, d in keys])
    return [*out, ""]


def scm_markdown(scm: Sequence[dict[str, Any]]) -> list[str]:
    """Each hint-reading training run's Semantic Cache outcome shares."""
    out = ["## Semantic Cache outcomes during training", "",
           "Share of each hint-reading run's lookups by outcome (from its checkpoint's lookups table).", ""]
    out += md_table(["method", "cell", "seed", "lookups", *OUTCOMES, "checkpoint"], [
        (r["method"], f"{r['scenario']} / {r['density']}", r["seed"], r["lookups"],
         *(fmt(100 * r[o], 1) for o in OUTCOMES), f"`{r['artifact']}`") for r in scm])
    return [*out, ""]


def top_up_markdown(top_ups: Sequence[dict[str, Any]]) -> list[str]:
    """Per top-up stage: the hints it extended and what evaluation still missed."""
    out = ["## Top-up: the conditions training missed, answered before evaluation", "",
           "Per training cell, the hints each hint-reading run replayed get the conditions those runs missed "
           "(`gen-hints --top-up`); the cell's evaluation replays the new version. 0 new conditions: nothing "
           "was missed and the hints stand as they were.", ""]
    out += md_table(["stage", "hints replayed in training", "evaluation replays", "new conditions",
                     "conditions evaluation still missed"], [
        (r["stage"], f"`{r['base']}`", f"`{r['artifact']}`", r["new_conditions"],
         "-" if r["eval_misses"] is None else r["eval_misses"]) for r in top_ups])
    return [*out, ""]


def kb_markdown(kb: Artifact) -> list[str]:
    """The KB the hints retrieved from: size, embedder, dimension."""
    s = kb.summary
    return ["## Knowledge base", "", f"`{kb.id}`: {kb.table('passages').num_rows} passages, embedder "
            f"`{s.get('embedder', kb.config.get('embedder'))}`, dimension {kb.config.get('dim')}.", ""]


def rollouts_markdown(rollout_table: Sequence[dict[str, Any]]) -> list[str]:
    """The seven metrics of each rollout the hints are generated from."""
    out = ["## Rollouts: the behaviour data the hints are generated from", "",
           "SR and CR in % of episodes; AS mean speed (m/s), TD distance (m), TS duration (s), SV speed std "
           "(m/s), AV longitudinal acceleration std (m/s^2), means over episodes.", ""]
    out += md_table(["scenario", "density", "policy", "episodes", *METRIC_NAMES, "artifact"], [
        (r["scenario"], r["density"], r["policy"], r["episodes"], fmt(r["SR"], 1), fmt(r["CR"], 1),
         *(fmt(r[m]) for m in METRIC_NAMES[2:]), f"`{r['artifact']}`") for r in rollout_table])
    return [*out, ""]


def hints_markdown(hints: Artifact, hint_table: Sequence[dict[str, Any]], overall: dict[str, Any],
                   window_ms: float) -> list[str]:
    """Per rollout cell: hint coverage, parsing, hallucination and latency; then the hints' overall shares."""
    out = ["## Hints: coverage, parsing, hallucination, latency", "",
           f"From `{hints.id}` ({overall['rows']} sampled responses). *Coverage*: share of the rollout's hint "
           "periods whose condition has at least one parsed hint. *Late*: share of responses slower than the "
           f"{window_ms:.0f} ms window, which the Semantic Cache answers from its fallback instead.", ""]
    out += md_table(["scenario", "density", "hint periods", "distinct conditions", "samples", "coverage %",
                     "parsed %", "hallucinated %", "latency p50 ms", "p95 ms", "late %"], [
        (r["scenario"], r["density"], r["hint_periods"], r["distinct_conditions"], r["samples"],
         fmt(100 * r["coverage"], 1), fmt(100 * r["parsed_share"], 1), fmt(100 * r["hallucination_rate"], 1),
         fmt(r["latency_p50_ms"], 0), fmt(r["latency_p95_ms"], 0), fmt(100 * r["late_share"], 1))
        for r in hint_table])
    out += ["", "Parse status and hallucination kinds over all responses:", ""]
    out += md_table(["status", "responses"], sorted(overall["status_counts"].items()))
    if overall["hallucination_kinds"]:
        out += [""]
        out += md_table(["hallucination kind", "responses"], sorted(overall["hallucination_kinds"].items()))
    out += ["", "Mean reward weights by hinted scenario class, raw (the response) and anchored (CSA, to the "
            "retrieved passages' priors):", ""]
    out += md_table(["class", "samples", *(f"raw {w}" for w in COMPONENTS), *COMPONENTS], [
        (c, v["samples"], *(fmt(v[f"raw_{w}"], 3) for w in COMPONENTS), *(fmt(v[w], 3) for w in COMPONENTS))
        for c, v in overall["weights_by_class"].items()])
    return [*out, "", *audit_markdown(overall.get("audit", {}))]


def audit_markdown(audit: dict[str, Any]) -> list[str]:
    """The hallucinations as measured: per scenario and kind, and what anchoring did (``hints.audit``)."""
    if not audit.get("flagged"):
        return []
    out = ["### Hallucinations, measured", "",
           "The surrogate hallucinates at the rate its config sets, so the overall share restates a setting. "
           "Measured here: how the hallucinations fall per scenario and kind (share of responses; a response "
           "may carry two kinds), and what anchoring did to those that change the weights.", ""]
    kinds = list(audit["by_scenario"][0]["kinds"])
    out += md_table(["scenario", "responses", "hallucinated %", *(f"{k} %" for k in kinds)], [
        (r["scenario"], r["responses"], fmt(100 * r["hallucinated"], 1), *(fmt(100 * r["kinds"][k], 1) for k in kinds))
        for r in audit["by_scenario"]])
    a = audit["anchoring"]
    out += ["", f"Anchoring (CSA) and the {a['weight_hallucinations']} weight hallucinations (skewed or inverted "
            f"weights; {a['judged']} with a clean response to the same prompt to judge by). The clean-noise band: "
            f"a clean response's largest weight difference from its prompt's other clean responses, 95th "
            f"percentile, {fmt(a['band_raw'], 3)} raw and {fmt(a['band_anchored'], 3)} anchored.", ""]
    out += md_table(["weights", "band", "mean distance to the clean mean", "outside the band"], [
        ("raw (the response)", fmt(a["band_raw"], 3), fmt(a["mean_distance_raw"], 3), a["outside_raw"]),
        ("anchored (what training reads)", fmt(a["band_anchored"], 3), fmt(a["mean_distance_anchored"], 3),
         a["outside_anchored"])])
    out += ["", f"Moved back within the band by anchoring: **{a['moved_back']}** of {a['outside_raw']} outside it "
            f"raw; pushed out of it: {a['pushed_out']}.", ""]
    return out


def verdicts_markdown(rows: Sequence[dict[str, Any]]) -> list[str]:
    """A verdict per claim, with the comparison and its interval (``pipelines.verdicts``, docs/repro.md)."""
    if not rows:
        return []
    counts = {v: sum(r["verdict"] == v for r in rows) for v in ("supported", "not supported", "inconclusive")}
    out = ["## Verdicts on the paper's claims", "",
           "Each claim of the paper, judged by the rule written in docs/repro.md (\"Verdicts\") before a run: "
           "paired episodes, a 95% interval that resamples training seeds and then episodes, at least two seeds. "
           "A claim that does not hold in SUMO is a result. Rows: " + ", ".join(f"{n} {v}" for v, n in counts.items())
           + ".", ""]
    out += md_table(["claim", "comparison", "ours [95% CI]", "seeds", "verdict", "why"], [
        (r["claim"], r["comparison"], "—" if r["estimate"] is None else
         f"{fmt(r['estimate'], 1)} [{fmt(r['lo'], 1)}, {fmt(r['hi'], 1)}] {r['unit']}", r["seeds"] or "—",
         f"**{r['verdict']}**", r["why"]) for r in rows])
    return [*out, ""]
