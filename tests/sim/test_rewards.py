"""The reward components' shape: the ranking of behaviours each term is there to make."""

from __future__ import annotations

import numpy as np
import pytest

from hcrmp_data.names import COMPONENTS
from hcrmp_data.rl.config import DEFAULT_PPO, TrainConfig
from hcrmp_data.sim.rewards import SUCCESS_BONUS, TERMINAL_PENALTY, TIME_COST, components

LIMIT, DT = 25.0, 0.1


def step(speed: float = 0.0, **kw: object) -> dict[str, float]:
    """The components of one step driven at ``speed`` along the road, ``kw`` overriding the rest."""
    args: dict[str, object] = dict(collided=False, off_road=False, success=False, risk=0.0, progress=speed * DT,
                                   speed_limit=LIMIT, dt=DT, accel=0.0, jerk=0.0, lat_accel=0.0)
    return components(**{**args, **kw})  # type: ignore[arg-type]


def total(speed: float = 0.0, **kw: object) -> float:
    """The env's scalar reward at its default weights (1, 1, 1): the sum of the components."""
    return sum(step(speed, **kw).values())


def test_efficiency_peaks_at_the_speed_limit() -> None:
    assert total(LIMIT) == pytest.approx(0.1 - TIME_COST)
    assert total(0.8 * LIMIT) < total(LIMIT)
    assert total(1.2 * LIMIT) < total(LIMIT)
    # speeding loses as much as driving as much slower
    assert total(1.2 * LIMIT) == pytest.approx(total(0.8 * LIMIT))


def test_standing_still_costs_the_time_cost_and_reversing_is_bounded() -> None:
    assert total(0.0) == pytest.approx(-TIME_COST)
    assert total(-LIMIT) == pytest.approx(-0.1 - TIME_COST)
    assert total(3.0 * LIMIT) == pytest.approx(-0.1 - TIME_COST)


def test_success_pays_once_and_a_crash_outweighs_waiting() -> None:
    assert total(LIMIT, success=True) - total(LIMIT) == pytest.approx(SUCCESS_BONUS)
    for end in ({"collided": True}, {"off_road": True}):
        assert total(**end) - total() == pytest.approx(-TERMINAL_PENALTY)
    gamma, timeout = DEFAULT_PPO["gamma"], TrainConfig().timeout_penalty
    assert TERMINAL_PENALTY > TIME_COST / (1 - gamma) + timeout * TERMINAL_PENALTY  # waiting costs less than a crash


def test_risk_is_safety_progress_is_efficiency() -> None:
    assert step(risk=1.0)["safety"] - step()["safety"] == pytest.approx(-0.1)
    assert step(LIMIT)["efficiency"] - step()["efficiency"] == pytest.approx(0.1)
    assert step(LIMIT)["safety"] == step()["safety"]
    assert step(risk=1.0)["efficiency"] == step()["efficiency"]


@pytest.mark.parametrize("weights", [(1 / 3, 1 / 3, 1 / 3), (0.7, 0.15, 0.15), (0.1, 0.8, 0.1), (1.0, 0.0, 0.0)])
def test_the_task_weighs_the_same_under_any_critic_weights(weights: tuple[float, float, float]) -> None:
    """Eq. 2's lambda trades off how the car drives; it cannot make a crash cheap, the goal worthless or
    waiting free (each critic carries a third of the outcome and of the time cost)."""
    lam = np.array(weights)

    def weighted(**kw: object) -> float:
        rewards = step(**kw)
        return float(lam @ np.array([rewards[c] for c in COMPONENTS]))

    assert weighted() == pytest.approx(-TIME_COST / 3)
    assert weighted(collided=True) - weighted() == pytest.approx(-TERMINAL_PENALTY / 3)
    assert weighted(success=True) - weighted() == pytest.approx(SUCCESS_BONUS / 3)
