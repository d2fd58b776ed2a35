"""The ego's longitudinal map: one gain for throttle and brake, capped by the powertrain."""

from __future__ import annotations

import numpy as np
import pytest

from hcrmp_data.sim import kinematics

LIMITS = kinematics.VehicleLimits()


def accel_of(command: float, speed: float = 15.0) -> float:
    state = kinematics.EgoState(0.0, 0.0, 0.0, speed)
    return kinematics.step(state, command, 0.0, 0.1, LIMITS).accel


def test_full_brake_full_throttle_and_the_cap() -> None:
    assert accel_of(-1.0) == pytest.approx(-LIMITS.max_brake)
    assert accel_of(1.0) == pytest.approx(LIMITS.max_accel)
    full = LIMITS.max_accel / LIMITS.max_brake  # 0.375: full throttle from here on
    assert accel_of(full) == pytest.approx(LIMITS.max_accel)
    assert accel_of(0.5 * full) == pytest.approx(0.5 * LIMITS.max_accel)


@pytest.mark.parametrize("command", [0.0, 0.1, -0.3])
def test_noise_about_a_command_keeps_its_mean_acceleration(command: float) -> None:
    """What the Beta-mean policy of evaluation does is what the noisy policy of training did on average.

    With the old map (3 m/s^2 at +1, 8 at -1) noise of std 0.1 about 0 braked by about -0.2 m/s^2.
    """
    noise = np.random.default_rng(0).normal(0.0, 0.1, 2000)
    noise = np.concatenate([noise, -noise])  # exactly symmetric: the mean is the command's
    mean = np.mean([accel_of(command + e) for e in np.clip(noise, -0.2, 0.2)])
    assert mean == pytest.approx(accel_of(command), abs=1e-6)
