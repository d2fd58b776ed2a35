"""Parsing every malformed kind, the ASR encoding with its low-density compensation, CSA anchoring."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hcrmp_data.hints.anchoring import anchor
from hcrmp_data.hints.encoding import COMPENSATION_VALUE, object_vector, scenario_vector
from hcrmp_data.hints.parse import STATUSES, parse_response
from hcrmp_data.kb.priors import WeightPrior

GOOD = {"scenario_class": "merging", "critical_agents": [{"direction": "front", "criticality": "high"}],
        "weights": {"safety": 0.5, "efficiency": 0.3, "comfort": 0.2}}


def _with(**changes: object) -> str:
    obj = json.loads(json.dumps(GOOD))
    for key, value in changes.items():
        if value is None:
            obj.pop(key)
        else:
            obj[key] = value
    return json.dumps(obj)


@pytest.mark.parametrize(("text", "status"), [
    (json.dumps(GOOD), "ok"),
    ("Sure! ```json\n" + json.dumps(GOOD) + "\n``` hope this helps", "ok"),
    ("", "empty"),
    (None, "empty"),
    ("the situation is dangerous", "not_json"),
    ("{\"scenario_class\": \"merging\", ", "not_json"),
    ("[1, 2, 3]", "not_object"),
    (_with(weights=None), "missing_field"),
    (_with(scenario_class="roundabout"), "bad_scenario"),
    (_with(critical_agents=[{"direction": "above", "criticality": "high"}]), "bad_agents"),
    (_with(critical_agents="front"), "bad_agents"),
    (_with(weights={"safety": 0.5, "efficiency": 0.5}), "bad_weights"),
    (_with(weights={"safety": "high", "efficiency": 0.3, "comfort": 0.2}), "bad_weights"),
    ('{"scenario_class": "merging", "critical_agents": [], "weights": {"safety": NaN, "efficiency": 0.5, '
     '"comfort": 0.5}}', "nan_weights"),
    (_with(weights={"safety": 1.5, "efficiency": -0.3, "comfort": -0.2}), "weights_range"),
    (_with(weights={"safety": 0.5, "efficiency": 0.5, "comfort": 0.5}), "weights_sum"),
])
def test_every_malformed_kind_has_a_status(text: str | None, status: str) -> None:
    parsed = parse_response(text)
    assert parsed.status == status and status in STATUSES
    assert parsed.ok == (status == "ok")


def test_near_one_sums_are_renormalised() -> None:
    parsed = parse_response(_with(weights={"safety": 0.33, "efficiency": 0.33, "comfort": 0.33}))
    assert parsed.ok and abs(sum(parsed.weights.values()) - 1.0) < 1e-12


def test_scenario_and_object_vectors() -> None:
    assert scenario_vector("emergency_obstacle").tolist() == [0, 0, 1, 0]
    dense = object_vector([("front", "high"), ("left", "low"), ("left", "medium"), ("pedestrian", "medium")])
    assert dense.tolist() == pytest.approx([1, 0, 2 / 3, 0, 0, 0, 0, 0, 2 / 3])


def test_low_density_compensation_fills_empty_categories() -> None:
    sparse = object_vector([("rear", "low")])
    assert sparse[4] == pytest.approx(1 / 3)
    assert np.all(np.delete(sparse, 4) == pytest.approx(COMPENSATION_VALUE))
    assert object_vector([]).tolist() == pytest.approx([COMPENSATION_VALUE] * 9)
    assert object_vector([], compensate=False).tolist() == [0.0] * 9
    assert COMPENSATION_VALUE < 1 / 3  # never read as an agent


def test_anchoring_projects_into_the_retrieved_priors() -> None:
    raw = {"safety": 0.1, "efficiency": 0.2, "comfort": 0.7}
    priors = [WeightPrior(lo=(0.5, 0.0, 0.0), hi=(1.0, 1.0, 0.3))]
    out = anchor(raw, priors)
    assert abs(sum(out.values()) - 1.0) < 1e-9
    assert out["safety"] >= 0.5 - 1e-9 and out["comfort"] <= 0.3 + 1e-9
    inside = {"safety": 0.6, "efficiency": 0.2, "comfort": 0.2}
    assert anchor(inside, priors) == pytest.approx(inside)
    assert anchor(raw, []) == raw


def test_exact_projection_matches_the_bisection() -> None:
    from hcrmp_data.hints.anchoring import project

    g = np.random.default_rng(0)
    for _ in range(500):
        lo = g.uniform(0, 0.3, 3)
        hi = np.minimum(1.0, lo + g.uniform(0.1, 1.0, 3))
        if hi.sum() < 1.0:
            hi = np.minimum(1.0, hi + (1.0 - hi.sum()))
        prior = WeightPrior(lo=tuple(lo), hi=tuple(hi))
        raw = dict(zip(("safety", "efficiency", "comfort"), g.dirichlet([1, 1, 1]), strict=True))
        fast, slow = project(prior, raw), prior.project(raw)
        assert fast == pytest.approx(slow, abs=1e-9)
        assert abs(sum(fast.values()) - 1.0) < 1e-12
