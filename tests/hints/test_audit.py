"""hints.audit: hallucination shares per scenario and kind, and anchoring judged by the clean-noise band."""

from __future__ import annotations

from typing import Any

import pytest

from hcrmp_data.hints.audit import COLUMNS, WEIGHT_KINDS, hallucination_audit
from hcrmp_data.hints.config import HALLUCINATION_KINDS, HintsConfig, SurrogateConfig
from hcrmp_data.hints.gen import gen_hints

from .conftest import random_conditions


def _row(prompt: str, weights: tuple[float, float, float], kinds: tuple[str, ...] = (),
         anchored: tuple[float, float, float] | None = None, scenario: str = "merging") -> dict[str, Any]:
    anchored = anchored or weights
    return {"prompt_hash": prompt, "scenario": scenario, "status": "ok", "hallucinated": bool(kinds),
            "hallucination_kinds": list(kinds), "safety": anchored[0], "efficiency": anchored[1],
            "comfort": anchored[2], "raw_safety": weights[0], "raw_efficiency": weights[1], "raw_comfort": weights[2]}


def test_the_band_and_moved_back_follow_their_definition() -> None:
    rows = [  # prompt a: clean responses 0.1 apart, so each is 0.1 from the other: band 0.1
        _row("a", (0.5, 0.3, 0.2)), _row("a", (0.6, 0.2, 0.2)),
        # 0.35 from the clean mean (0.55, 0.25, 0.2) raw; anchored back to 0.05 from it
        _row("a", (0.2, 0.6, 0.2), ("inverted_weights",), anchored=(0.5, 0.3, 0.2)),
        # a kind that leaves the weights alone is not judged
        _row("a", (0.55, 0.25, 0.2), ("wrong_scenario",), scenario="merging"),
        # prompt b has no clean response: no reference
        _row("b", (0.1, 0.1, 0.8), ("skewed_weights",), scenario="trilemma"),
    ]
    audit = hallucination_audit(rows)
    a = audit["anchoring"]
    assert a["band_raw"] == pytest.approx(0.1) and a["band_anchored"] == pytest.approx(0.1)
    assert a["weight_hallucinations"] == 2 and a["judged"] == 1
    assert a["mean_distance_raw"] == pytest.approx(0.35) and a["mean_distance_anchored"] == pytest.approx(0.05)
    assert (a["outside_raw"], a["outside_anchored"], a["moved_back"], a["pushed_out"]) == (1, 0, 1, 0)
    shares = {r["scenario"]: r for r in audit["by_scenario"]}
    assert shares["merging"]["responses"] == 4 and shares["merging"]["hallucinated"] == pytest.approx(0.5)
    assert shares["merging"]["kinds"]["inverted_weights"] == pytest.approx(0.25)
    assert shares["trilemma"]["kinds"]["skewed_weights"] == 1.0 and shares["all"]["responses"] == 5


def test_real_llm_responses_carry_no_flag_and_nothing_is_measured() -> None:
    row = {**_row("a", (0.5, 0.3, 0.2)), "hallucinated": None}
    assert hallucination_audit([row]) == {"flagged": False, "by_scenario": [], "anchoring": {}}


@pytest.mark.parametrize("retrieval", [True, False])
def test_on_real_surrogate_hints(tmp_path, kb_id, rollout_factory, retrieval: bool) -> None:  # noqa: ANN001
    rid = rollout_factory(random_conditions(60, seed=4))
    config = HintsConfig(samples=4, retrieval=retrieval, surrogate=SurrogateConfig(rate=0.5))
    hints = gen_hints(tmp_path, config, conditions=[rid], kb=kb_id if retrieval else None).artifact
    table = hints.table("hints", columns=list(COLUMNS)).to_pylist()
    audit = hallucination_audit(table)
    everything = next(r for r in audit["by_scenario"] if r["scenario"] == "all")
    assert everything["responses"] == len(table)
    assert everything["hallucinated"] == pytest.approx(sum(r["hallucinated"] for r in table) / len(table))
    assert set(everything["kinds"]) == set(HALLUCINATION_KINDS)
    assert max(everything["kinds"].values()) <= everything["hallucinated"] <= sum(everything["kinds"].values())
    a = audit["anchoring"]
    assert a["weight_hallucinations"] == sum(bool(set(r["hallucination_kinds"]) & set(WEIGHT_KINDS)) for r in table)
    assert 0 < a["judged"] <= a["weight_hallucinations"] and a["outside_raw"] > 0
    if retrieval:  # anchoring pulls the weight hallucinations towards the clean responses
        assert a["mean_distance_anchored"] < a["mean_distance_raw"]
    else:  # nothing to anchor to: anchored = raw, nothing moves
        assert a["band_anchored"] == a["band_raw"] and a["outside_anchored"] == a["outside_raw"]
        assert a["moved_back"] == a["pushed_out"] == 0
