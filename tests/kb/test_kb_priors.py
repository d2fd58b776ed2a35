"""Weight priors: parsing, feasibility, intersection and the exact projection the CSA anchors with."""

from __future__ import annotations

import pytest

from hcrmp_data.kb.priors import PriorError, WeightPrior, combine_priors


def test_from_json_fills_unbounded_attributes() -> None:
    prior = WeightPrior.from_json({"safety": [0.5, 1.0]})
    assert prior.lo == (0.5, 0.0, 0.0) and prior.hi == (1.0, 1.0, 1.0)
    assert prior.to_json() == {"safety": [0.5, 1.0]}


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"safety": [1.2, 1.0]}, "must lie in [0, 1]"),
        ({"safety": [-0.1, 0.5]}, "must lie in [0, 1]"),
        ({"safety": [0.6, 0.4]}, "above upper bound"),
        ({"safety": [0.6, 1.0], "comfort": [0.5, 1.0]}, "lower bounds sum to 1.100"),
        ({"safety": [0.0, 0.3], "efficiency": [0.0, 0.3], "comfort": [0.0, 0.3]}, "upper bounds sum to 0.900"),
        ({"speed": [0.1, 0.2]}, "unknown attribute 'speed'"),
        ({"safety": [0.5]}, "expected [lo, hi]"),
        ({"safety": [True, 1.0]}, "expected [lo, hi]"),
        ({}, "is empty"),
        ([0.5, 1.0], "expected an object"),
    ],
)
def test_bad_priors_say_why(data: object, message: str) -> None:
    with pytest.raises(PriorError, match=message.replace("[", r"\[").replace("]", r"\]")):
        WeightPrior.from_json(data)


def test_projection_known_answers() -> None:
    prior = WeightPrior.from_json({"safety": [0.5, 1.0]})
    # (0.2, 0.5, 0.3) -> safety raised to 0.5, the 0.3 excess taken equally from the others.
    out = prior.project({"safety": 0.2, "efficiency": 0.5, "comfort": 0.3})
    assert out == pytest.approx({"safety": 0.5, "efficiency": 0.35, "comfort": 0.15}, abs=1e-9)
    assert sum(out.values()) == pytest.approx(1.0, abs=1e-12)
    # already feasible: unchanged
    inside = {"safety": 0.6, "efficiency": 0.3, "comfort": 0.1}
    assert prior.project(inside) == pytest.approx(inside, abs=1e-9)
    # clipping at zero: (0.0, 0.1, 0.9) with safety >= 0.8 and comfort <= 0.1
    tight = WeightPrior.from_json({"safety": [0.8, 1.0], "comfort": [0.0, 0.1]})
    out = tight.project({"safety": 0.0, "efficiency": 0.1, "comfort": 0.9})
    assert out == pytest.approx({"safety": 0.8, "efficiency": 0.1, "comfort": 0.1}, abs=1e-9)
    assert tight.contains(out)


def test_projection_needs_all_weights() -> None:
    with pytest.raises(PriorError, match="missing weight for 'comfort'"):
        WeightPrior.unconstrained().project({"safety": 0.5, "efficiency": 0.5})


def test_intersect_and_combine_skip_conflicts() -> None:
    a = WeightPrior.from_json({"safety": [0.6, 1.0]})
    b = WeightPrior.from_json({"safety": [0.0, 0.4]})
    c = WeightPrior.from_json({"comfort": [0.0, 0.2]})
    assert a.intersect(b) is None
    combined = combine_priors([a, b, c])  # b contradicts a (better ranked) and is skipped
    assert combined.lo == (0.6, 0.0, 0.0)
    assert combined.hi == (1.0, 1.0, 0.2)
    assert combine_priors([]) == WeightPrior.unconstrained()
