"""A verdict per claim of the paper: supported, not supported or inconclusive, by the rule of docs/repro.md.

The rule was written before a run at learning budgets, and this module is that rule. The unit is a
training seed; every comparison is paired: method A's evaluation episode ``e`` of training seed ``s``
against method B's episode ``e`` of seed ``s`` (the evaluation's paired episodes share their scenario
seeds). The 95% interval is ``rl.stats.bootstrap_ci``'s: resample seeds, then episodes within each
seed, so the spread between seeds is in it. Fewer than ``MIN_SEEDS`` seeds, or a cell not evaluated:
inconclusive, whatever the numbers.

* A is better than B (HCRMP against a baseline, against an ablation): the SR difference A - B in points.
  Supported when its interval is above 0; not supported when it is below 0, or inside +-``TIE_MARGIN``
  (a tie does not make A better); inconclusive otherwise.
* A stated number (``paper_results.toml`` claims with cells): our mean over the same cells against the
  paper's value. For HCRMP a number is a floor on its quality (SR at least, CR and AV at most); for a
  baseline, a ceiling (VLM-RL's CR "reaches" 43.7%: at least that). Supported when the interval clears
  the value less the margin (``STATED_MARGIN`` points for SR and CR, ``RELATIVE_MARGIN`` of the value
  otherwise), not supported when it misses it entirely, inconclusive otherwise.
* Several pairs (HCRMP above every baseline in a cell, Table 3's ordering): supported when every pair is,
  not supported when one is not, inconclusive otherwise.
* Hallucination robustness, two parts judged as "better" and then as a group: LLM-dominated RL (llm-reward)
  loses SR from the lowest to the highest swept rate, and it loses more than LLM-hinted RL (hcrmp): the
  difference of the two drops, paired. (The rule first judged the difference alone; docs/repro.md says why
  and when it changed.)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np

from hcrmp_data.names import RATE_METRICS
from hcrmp_data.pipelines.paper_results import claim_cells, table3_cell
from hcrmp_data.rl.stats import bootstrap_ci
from hcrmp_data.seeding import derive_seed

MIN_SEEDS = 2  # training seeds a verdict needs in every cell it reads
TIE_MARGIN = 5.0  # SR points: a difference whose interval lies inside +-this is a tie
STATED_MARGIN = 10.0  # SR / CR points a stated number may be missed by and still hold
RELATIVE_MARGIN = 0.25  # the same for other metrics (AV), as a share of the paper's value
RESAMPLES = 10_000  # bootstrap resamples per interval
CONFIDENCE = 0.95
BASELINES = ("ppo", "llm-reward", "vlm-reward", "curriculum-ppo")  # Tables 1-2's comparison
ABLATIONS = ("hcrmp-no-asr", "hcrmp-no-csa", "hcrmp-no-scm", "mc-ppo")  # Table 3's, and ours without hints
ROBUST, DOMINATED = "hcrmp", "llm-reward"  # the hallucination claim's two methods
EPISODE_COLUMNS = ("method", "train_seed", "episode", "scenario", "density", "SR", "CR", "AV")
LOWER_IS_BETTER = ("CR", "AV")

Cell = tuple[str, str]  # (scenario, density)
Runs = dict[tuple[str, str, str, float | None], dict[int, dict[int, dict[str, float]]]]


def collect_runs(evals: Iterable[tuple[float | None, Sequence[Mapping[str, Any]]]]) -> Runs:
    """Episodes by (method, scenario, density, rate) -> training seed -> episode -> metrics (SR, CR in %)."""
    runs: Runs = {}
    for rate, episodes in evals:
        for e in episodes:
            seeds = runs.setdefault((e["method"], e["scenario"], e["density"], rate), {})
            seeds.setdefault(int(e["train_seed"]), {})[int(e["episode"])] = {
                m: float(e[m]) * (100.0 if m in RATE_METRICS else 1.0) for m in ("SR", "CR", "AV")}
    return runs


def _matrix(runs: Runs, terms: Sequence[tuple[float, str, float | None]], cells: Sequence[Cell],
            metric: str) -> tuple[np.ndarray | None, str]:
    """``sum_k c_k * metric(method_k, rate_k)`` per (seed, episode), cells side by side: ``[seeds, episodes]``.

    Only the seeds every term has in every cell, and the episodes they share; (None, why) when too few.
    """
    keys = [(m, s, d, r) for _, m, r in terms for s, d in cells]
    missing = [k for k in keys if k not in runs]
    if missing:
        method, scenario, density, rate = missing[0]
        at = f" at rate {rate:g}" if rate is not None else ""
        return None, f"{method} not evaluated on {scenario}/{density}{at}"
    seeds = sorted(set.intersection(*(set(runs[k]) for k in keys)))
    if len(seeds) < MIN_SEEDS:
        return None, f"{len(seeds)} training seed(s) in common, {MIN_SEEDS} needed"
    rows = []
    for seed in seeds:
        row: list[float] = []
        for s, d in cells:
            cell_keys = [(m, s, d, r) for _, m, r in terms]
            episodes = sorted(set.intersection(*(set(runs[k][seed]) for k in cell_keys)))
            row += [sum(c * runs[(m, s, d, r)][seed][e][metric] for c, m, r in terms) for e in episodes]
        rows.append(row)
    width = min(len(r) for r in rows)
    if width == 0:
        return None, "no paired episodes"
    return np.array([r[:width] for r in rows]), ""


def _interval(matrix: np.ndarray, key: str) -> dict[str, float]:
    mean, lo, hi = bootstrap_ci(matrix, RESAMPLES, CONFIDENCE, derive_seed(0, "verdict", key))
    return {"estimate": mean, "lo": lo, "hi": hi, "seeds": int(matrix.shape[0])}


def judge_better(lo: float, hi: float) -> tuple[str, str]:
    """The verdict on "A is better than B" from the interval of A - B (module docstring)."""
    if lo > 0:
        return "supported", "the whole interval is above 0"
    if hi < 0:
        return "not supported", "the whole interval is below 0: the other method is better"
    if lo >= -TIE_MARGIN and hi <= TIE_MARGIN:
        return "not supported", f"a tie: the interval lies inside +-{TIE_MARGIN:g} points"
    return "inconclusive", "the interval spans 0 and is wider than the tie margin"


def judge_stated(lo: float, hi: float, value: float, margin: float, at_least: bool) -> tuple[str, str]:
    """The verdict on a stated number: our interval against the paper's value less the margin."""
    if at_least:
        bound = value - margin
        if lo >= bound:
            return "supported", f"the interval is at or above {bound:.3g}"
        if hi < bound:
            return "not supported", f"the whole interval is below {bound:.3g}"
    else:
        bound = value + margin
        if hi <= bound:
            return "supported", f"the interval is at or below {bound:.3g}"
        if lo > bound:
            return "not supported", f"the whole interval is above {bound:.3g}"
    return "inconclusive", f"the interval spans {bound:.3g}"


def judge_all(verdicts: Sequence[str]) -> str:
    """Several pairs: supported if every one is, not supported if one is not, inconclusive otherwise."""
    if verdicts and all(v == "supported" for v in verdicts):
        return "supported"
    return "not supported" if "not supported" in verdicts else "inconclusive"


def _row(claim: str, kind: str, comparison: str, unit: str, matrix: np.ndarray | None, why: str,
         judge: Callable[[float, float], tuple[str, str]]) -> dict[str, Any]:
    row: dict[str, Any] = {"claim": claim, "kind": kind, "comparison": comparison, "unit": unit,
                           "estimate": None, "lo": None, "hi": None, "seeds": 0}
    if matrix is None:
        return {**row, "verdict": "inconclusive", "why": why}
    row.update(_interval(matrix, f"{kind}|{comparison}"))
    verdict, why = judge(row["lo"], row["hi"])
    return {**row, "verdict": verdict, "why": why}


def better_row(runs: Runs, claim: str, kind: str, a: str, b: str, cells: Sequence[Cell],
               rate: float | None) -> dict[str, Any]:
    """The SR of ``a`` against ``b`` over ``cells``, paired."""
    matrix, why = _matrix(runs, [(1.0, a, rate), (-1.0, b, rate)], cells, "SR")
    where = cells[0][0] + "/" + cells[0][1] if len(cells) == 1 else f"{len(cells)} cells"
    return _row(claim, kind, f"SR {a} - {b}, {where}", "points", matrix, why, judge_better)


def stated_rows(paper: Mapping[str, Any], runs: Runs, rate: float | None) -> list[dict[str, Any]]:
    """A verdict per number the paper states; the ones with no cells to compute it from are inconclusive."""
    from hcrmp_data.rl.methods import METHODS

    by_row = {m.paper_row: name for name, m in METHODS.items() if m.paper_row}
    out = []
    for claim in paper["claims"]:
        method = by_row.get(claim["row"])
        if not claim["cells"] or method is None:
            out.append(_row(claim["text"], "stated", claim["metric"], claim["unit"], None,
                            "not computable here: " + claim.get("note", "no counterpart"), judge_better))
            continue
        cells = claim_cells(paper, claim)
        metric, value = claim["metric"], float(claim["value"])
        at_least = (metric not in LOWER_IS_BETTER) == (method == ROBUST)
        margin = STATED_MARGIN if metric in RATE_METRICS else RELATIVE_MARGIN * value
        matrix, why = _matrix(runs, [(1.0, method, rate)], cells, metric)
        bound = f"at least {value:g} - {margin:.3g}" if at_least else f"at most {value:g} + {margin:.3g}"
        out.append(_row(claim["text"], "stated", f"{method} {metric} over {len(cells)} cells, {bound}",
                        claim["unit"], matrix, why, partial(judge_stated, value=value, margin=margin,
                                                            at_least=at_least)))
    return out


def ranking_rows(runs: Runs, rate: float | None) -> list[dict[str, Any]]:
    """HCRMP against each baseline, per cell evaluated with both and over all of them; a verdict per cell."""
    cells = sorted({(s, d) for m, s, d, r in runs if m == ROBUST and r == rate})
    out = []
    for scenario, density in cells:
        pairs = [better_row(runs, "HCRMP outperforms the baselines", "ranking", ROBUST, b, [(scenario, density)],
                            rate) for b in BASELINES if (b, scenario, density, rate) in runs]
        if pairs:
            out += pairs
            out.append(_group("HCRMP outperforms the baselines", "ranking", f"every baseline, {scenario}/{density}",
                              pairs))
    for b in BASELINES:
        shared = [c for c in cells if (b, *c, rate) in runs]
        if len(shared) > 1:
            out.append(better_row(runs, "HCRMP outperforms the baselines", "ranking", ROBUST, b, shared, rate))
    return out


def ablation_rows(paper: Mapping[str, Any], runs: Runs, rate: float | None) -> list[dict[str, Any]]:
    """Table 3's ordering: full HCRMP above each ablation in the ablation's cell."""
    cell = table3_cell(paper)
    pairs = [better_row(runs, "Table 3: the full HCRMP outperforms each ablation", "ablation", ROBUST, a, [cell],
                        rate) for a in ABLATIONS if (a, *cell, rate) in runs]
    if not pairs:
        return []
    return [*pairs, _group("Table 3: the full HCRMP outperforms each ablation", "ablation",
                           f"every ablation, {cell[0]}/{cell[1]}", pairs)]


def hallucination_rows(runs: Runs) -> list[dict[str, Any]]:
    """The claim has two parts, both paired from the lowest to the highest swept rate: llm-reward's SR drops
    (LLM-dominated RL degrades), and it drops more than hcrmp's (LLM-hinted RL holds); it needs both."""
    rates = sorted({r for *_, r in runs if r is not None})
    claim = "LLM-hinted RL (HCRMP) is robust to hallucinations where LLM-dominated RL degrades"
    if len(rates) < 2:
        return [_row(claim, "hallucination", "SR drop, llm-reward - hcrmp", "points", None,
                     "no hallucination sweep with two rates or more in this run", judge_better)]
    low, high = rates[0], rates[-1]
    cells = sorted({(s, d) for m, s, d, r in runs if m == ROBUST and r == low})
    where = f"from rate {low:g} to {high:g}, {len(cells)} cell(s)"
    degrades = _matrix(runs, [(1.0, DOMINATED, low), (-1.0, DOMINATED, high)], cells, "SR")
    holds = _matrix(runs, [(1.0, DOMINATED, low), (-1.0, DOMINATED, high), (-1.0, ROBUST, low), (1.0, ROBUST, high)],
                    cells, "SR")
    pairs = [_row(claim, "hallucination", f"llm-reward's SR drop {where}", "points", *degrades, judge_better),
             _row(claim, "hallucination", f"SR drop {where}, llm-reward - hcrmp", "points", *holds, judge_better)]
    return [*pairs, _group(claim, "hallucination", "both: llm-reward degrades, and more than hcrmp", pairs)]


def _group(claim: str, kind: str, comparison: str, pairs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    verdict = judge_all([p["verdict"] for p in pairs])
    return {"claim": claim, "kind": kind, "comparison": comparison, "unit": "points", "estimate": None, "lo": None,
            "hi": None, "seeds": min(p["seeds"] for p in pairs), "verdict": verdict,
            "why": f"{sum(p['verdict'] == 'supported' for p in pairs)} of {len(pairs)} pairs supported"}


def verdict_rows(paper: Mapping[str, Any], runs: Runs, rate: float | None) -> list[dict[str, Any]]:
    """Every claim's rows at the run's main hallucination ``rate``; the sweep claim over all rates."""
    return [*stated_rows(paper, runs, rate), *ranking_rows(runs, rate), *ablation_rows(paper, runs, rate),
            *hallucination_rows(runs)]


__all__ = ["EPISODE_COLUMNS", "collect_runs", "judge_better", "judge_stated", "verdict_rows"]
