"""The reward components' shape: the ranking of behaviours each term is there to make."""

from __future__ import annotations

import pytest

from hcrmp_data.sim.rewards import TERMINAL_PENALTY, TIME_COST, components

LIMIT, DT = 25.0, 0.1


def efficiency(speed: float, success: bool = False) -> float:
    """The efficiency reward of one step driven at ``speed`` along the road."""
    return components(collided=False, off_road=False, success=success, risk=0.0, progress=speed * DT,
                      speed_limit=LIMIT, dt=DT, accel=0.0, jerk=0.0, lat_accel=0.0)["efficiency"]


def test_efficiency_peaks_at_the_speed_limit() -> None:
    assert efficiency(LIMIT) == pytest.approx(0.1 - TIME_COST)
    assert efficiency(0.8 * LIMIT) < efficiency(LIMIT)
    assert efficiency(1.2 * LIMIT) < efficiency(LIMIT)
    # speeding loses as much as driving as much slower
    assert efficiency(1.2 * LIMIT) == pytest.approx(efficiency(0.8 * LIMIT))


def test_standing_still_costs_the_time_cost_and_reversing_is_bounded() -> None:
    assert efficiency(0.0) == pytest.approx(-TIME_COST)
    assert efficiency(-LIMIT) == pytest.approx(-0.1 - TIME_COST)
    assert efficiency(3.0 * LIMIT) == pytest.approx(-0.1 - TIME_COST)


def test_success_pays_once_and_a_crash_outweighs_waiting() -> None:
    assert efficiency(LIMIT, success=True) == pytest.approx(1.0 + 0.1 - TIME_COST)
    crash = components(collided=True, off_road=False, success=False, risk=0.0, progress=0.0,
                       speed_limit=LIMIT, dt=DT, accel=0.0, jerk=0.0, lat_accel=0.0)
    assert crash["safety"] == -TERMINAL_PENALTY
    assert TERMINAL_PENALTY > 2 * TIME_COST / (1 - 0.99)  # waiting forever costs far less than a crash
