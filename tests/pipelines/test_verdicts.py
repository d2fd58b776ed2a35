"""pipelines.verdicts: the rule of docs/repro.md ("Verdicts"), claim by claim, on episode rows."""

from __future__ import annotations

from typing import Any

import pytest

from hcrmp_data.pipelines import verdicts as v
from hcrmp_data.pipelines.paper_results import load_paper_results


def episodes(method: str, success: list[float], seeds: int = 3, cell: tuple[str, str] = ("trilemma", "medium"),
             collided: float = 0.0, av: float = 1.0) -> list[dict[str, Any]]:
    """Evaluation episode rows: ``success[i]`` is the success share of seed i (20 episodes each)."""
    rows = []
    for seed in range(seeds):
        share = success[seed % len(success)]
        for e in range(20):
            rows.append({"method": method, "train_seed": seed, "episode": e, "scenario": cell[0], "density": cell[1],
                         "SR": float(e < round(20 * share)), "CR": collided, "AV": av})
    return rows


def by_comparison(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {r["comparison"]: r for r in rows}


@pytest.mark.parametrize(("lo", "hi", "verdict"), [
    (1.0, 10.0, "supported"), (-10.0, -1.0, "not supported"), (-3.0, 4.0, "not supported"),
    (-10.0, 20.0, "inconclusive"), (0.0, 20.0, "inconclusive")])
def test_judge_better(lo: float, hi: float, verdict: str) -> None:
    assert v.judge_better(lo, hi)[0] == verdict


def test_judge_stated_is_a_floor_or_a_ceiling() -> None:
    assert v.judge_stated(75.0, 90.0, 80.0, 10.0, at_least=True)[0] == "supported"
    assert v.judge_stated(50.0, 65.0, 80.0, 10.0, at_least=True)[0] == "not supported"
    assert v.judge_stated(60.0, 90.0, 80.0, 10.0, at_least=True)[0] == "inconclusive"
    assert v.judge_stated(20.0, 45.0, 37.5, 10.0, at_least=False)[0] == "supported"
    assert v.judge_stated(50.0, 60.0, 37.5, 10.0, at_least=False)[0] == "not supported"


def test_ranking_supported_tied_and_short_of_seeds() -> None:
    paper = load_paper_results()
    runs = v.collect_runs([(None, episodes("hcrmp", [0.9, 0.85, 0.95]) + episodes("ppo", [0.1, 0.2, 0.15])
                                + episodes("vlm-reward", [0.9, 0.85, 0.95]))])
    rows = by_comparison(v.verdict_rows(paper, runs, None))
    better = rows["SR hcrmp - ppo, trilemma/medium"]
    assert better["verdict"] == "supported" and better["seeds"] == 3
    assert better["estimate"] == pytest.approx(75.0) and 0 < better["lo"] < better["estimate"] < better["hi"]
    tie = rows["SR hcrmp - vlm-reward, trilemma/medium"]
    assert tie["verdict"] == "not supported" and tie["estimate"] == 0.0 and "tie" in tie["why"]
    group = rows["every baseline, trilemma/medium"]
    assert group["verdict"] == "not supported" and group["why"] == "1 of 2 pairs supported"
    one_seed = v.collect_runs([(None, episodes("hcrmp", [0.9], seeds=1) + episodes("ppo", [0.1], seeds=1))])
    short = by_comparison(v.verdict_rows(paper, one_seed, None))["SR hcrmp - ppo, trilemma/medium"]
    assert short["verdict"] == "inconclusive" and short["estimate"] is None and "2 needed" in short["why"]


def test_intervals_are_deterministic() -> None:
    paper = load_paper_results()
    rows = episodes("hcrmp", [0.6, 0.3, 0.9]) + episodes("hcrmp-no-asr", [0.5, 0.4, 0.2])
    first = v.verdict_rows(paper, v.collect_runs([(None, rows)]), None)
    assert first == v.verdict_rows(paper, v.collect_runs([(None, list(reversed(rows)))]), None)
    ablation = by_comparison(first)["SR hcrmp - hcrmp-no-asr, trilemma/medium"]
    assert ablation["kind"] == "ablation" and ablation["verdict"] == "inconclusive"  # seeds disagree


def test_stated_numbers_need_every_cell_and_read_the_direction() -> None:
    paper = load_paper_results()
    high = [("occluded_pedestrian", "high"), ("trilemma", "high")]
    good = [r for c in high for r in episodes("hcrmp", [0.95, 1.0], seeds=2, cell=c, av=1.0)]
    rows = {r["claim"]: r for r in v.stated_rows(paper, v.collect_runs([(None, good)]), None)}
    sr = next(r for t, r in rows.items() if "a SR of 62.5%" in t)
    cr = next(r for t, r in rows.items() if "a CR of 37.5%" in t)
    av = next(r for t, r in rows.items() if "an AV of 1.72" in t)
    assert sr["verdict"] == "supported" and "at least 62.5 - 10" in sr["comparison"]
    assert cr["verdict"] == "supported" and "at most 37.5 + 10" in cr["comparison"]  # no collisions
    assert av["verdict"] == "supported"
    overall = next(r for t, r in rows.items() if "80.3%" in t)
    assert overall["verdict"] == "inconclusive" and "not evaluated on overtaking/low" in overall["why"]
    bad = [r for c in high for r in episodes("hcrmp", [0.1, 0.2], seeds=2, cell=c, collided=1.0, av=4.0)]
    rows = {r["claim"]: r for r in v.stated_rows(paper, v.collect_runs([(None, bad)]), None)}
    assert {r["verdict"] for t, r in rows.items() if "particularly in high-density" in t} == {"not supported"}


def test_hallucination_robustness_needs_llm_reward_to_degrade_and_more_than_hcrmp() -> None:
    paper = load_paper_results()
    evals = [(0.0, episodes("hcrmp", [0.8]) + episodes("llm-reward", [0.8])),
             (0.6, episodes("hcrmp", [0.75]) + episodes("llm-reward", [0.2]))]
    degrades, holds, both = v.hallucination_rows(v.collect_runs(evals))
    assert degrades["verdict"] == "supported" and degrades["estimate"] == pytest.approx(60.0)
    assert holds["verdict"] == "supported" and holds["estimate"] == pytest.approx(55.0)  # (80 - 20) - (80 - 75)
    assert both["verdict"] == "supported"
    # llm-reward holds and hcrmp gains: the difference of drops is positive, but nothing degraded
    flat = [(0.0, episodes("hcrmp", [0.65]) + episodes("llm-reward", [0.9])),
            (0.6, episodes("hcrmp", [0.95]) + episodes("llm-reward", [0.9]))]
    degrades, holds, both = v.hallucination_rows(v.collect_runs(flat))
    assert holds["verdict"] == "supported" and degrades["verdict"] == "not supported"
    assert both["verdict"] == "not supported"
    assert v.verdict_rows(paper, v.collect_runs(evals[:1]), 0.0)[-1]["verdict"] == "inconclusive"
