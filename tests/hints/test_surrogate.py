"""The surrogate backend: deterministic replays, differing samples, the calibrated hallucination model."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hcrmp_data.errors import ConfigError
from hcrmp_data.hints.backends import Request
from hcrmp_data.hints.backends.surrogate import HALLUCINATION_KINDS, SurrogateBackend, rule_weights
from hcrmp_data.hints.config import SurrogateConfig
from hcrmp_data.hints.parse import parse_response

from .conftest import random_conditions


def _requests(n_conditions: int, samples: int, seed: int = 0) -> list[Request]:
    conds = random_conditions(n_conditions, seed=seed)
    return [Request(c.prompt_hash("t"), s, s, "", c) for c in conds for s in range(samples)]


def test_replays_are_exact_and_samples_differ() -> None:
    reqs = _requests(5, 4)
    a = SurrogateBackend().complete(reqs)
    b = SurrogateBackend().complete(reqs)
    assert a == b
    texts = {r.text for r in a[:4]}
    assert len(texts) == 4  # the 4 samples of one condition differ
    assert all(parse_response(r.text).ok for r in a)
    assert SurrogateBackend(seed=1).complete(reqs[:4]) != a[:4]


def test_hallucination_rate_matches_the_paper() -> None:
    replies = SurrogateBackend().complete(_requests(1500, 4))
    rate = np.mean([r.hallucinated for r in replies])
    n = len(replies)
    sigma = (0.4205 * 0.5795 / n) ** 0.5
    assert abs(rate - 0.4205) < 4 * sigma  # 42.05% hallucinate, 57.95% do not
    kinds = {k for r in replies for k in r.hallucination_kinds}
    assert kinds == set(HALLUCINATION_KINDS)
    assert all(bool(r.hallucination_kinds) == r.hallucinated for r in replies)


def test_configurable_rate_and_kinds() -> None:
    reqs = _requests(100, 2)
    none = SurrogateBackend(SurrogateConfig(rate=0.0)).complete(reqs)
    assert not any(r.hallucinated for r in none)
    inverted = SurrogateBackend(SurrogateConfig(rate=1.0, kinds={"inverted_weights": 1.0})).complete(reqs)
    assert all(r.hallucination_kinds == ("inverted_weights",) for r in inverted)
    for clean, bad in zip(none, inverted, strict=True):
        w_clean = json.loads(clean.text)["weights"]
        w_bad = json.loads(bad.text)["weights"]
        order = sorted(w_clean, key=w_clean.get)
        if len(set(w_clean.values())) == 3:
            assert max(w_bad, key=w_bad.get) == order[0]
    with pytest.raises(ConfigError, match="nonsense"):
        SurrogateConfig(kinds={"nonsense": 1.0})
    with pytest.raises(ConfigError, match="rate"):
        SurrogateConfig(rate=1.5)


def test_wrong_scenario_changes_the_class() -> None:
    reqs = _requests(50, 1)
    replies = SurrogateBackend(SurrogateConfig(rate=1.0, kinds={"wrong_scenario": 1.0},
                                               second_kind_prob=0.0)).complete(reqs)
    labels = ("overtaking", "merging", "emergency_obstacle", "urban_pedestrian")
    for req, reply in zip(reqs, replies, strict=True):
        assert json.loads(reply.text)["scenario_class"] != labels[req.condition["scenario"]]


def test_latency_model_is_seeded_and_spread_around_the_window() -> None:
    replies = SurrogateBackend().complete(_requests(500, 2))
    lat = np.array([r.latency_ms for r in replies])
    assert np.all(lat > 0)
    late = np.mean(lat > 1000.0)
    assert 0.1 < late < 0.4  # a real share is late at the 1 s window, most are not
    assert 500 < np.median(lat) < 800


def test_rules_raise_safety_with_danger_and_density() -> None:
    calm, danger = random_conditions(1)[0], None
    bins = list(calm.bins)
    bins[1] = 0
    bins[7:] = [0] * 9
    calm = type(calm)(tuple(bins))
    bins[1] = 2
    bins[7] = 3
    danger = type(calm)(tuple(bins))
    assert rule_weights(danger)["safety"] > rule_weights(calm)["safety"] + 0.2
    assert abs(sum(rule_weights(danger).values()) - 1.0) < 1e-9


def test_second_kind_acts_on_what_the_first_left() -> None:
    """Dropping the only agent, then misplacing one, must not crash: the second kind is drawn from
    what can still apply (a regression: a 1-agent condition at rate 1)."""
    from hcrmp_data.hints.conditions import Condition

    cfg = SurrogateConfig(rate=1.0, kinds={"dropped_agent": 1.0, "misplaced_agent": 1.0}, second_kind_prob=1.0)
    base = random_conditions(1)[0].bins
    one_agent = Condition((*base[:7], 3, 0, 0, 0, 0, 0, 0, 0, 0))
    no_agent = Condition((*base[:7], *([0] * 9)))
    reqs = [Request(c.prompt_hash("t"), s, s, "", c) for c in (one_agent, no_agent) for s in range(20)]
    replies = SurrogateBackend(cfg).complete(reqs)
    for req, reply in zip(reqs, replies, strict=True):
        if req.condition is no_agent:
            assert not reply.hallucinated  # nothing configured can apply to a scene with no agents
        else:
            assert reply.hallucinated and len(reply.hallucination_kinds) >= 1
            assert parse_response(reply.text).ok
