"""The ego's kinematic bicycle model: what the two normalised actions do to the car.

Action[0] in [-1, 1]: the longitudinal command, an acceleration of ``action * max_brake`` that the
powertrain caps at ``max_accel``: brake below 0 (full brake at -1), throttle above (full throttle from
``max_accel / max_brake`` = 0.375 on). One gain both ways makes the map linear around zero, so that
noise which is symmetric about a command does not change the mean acceleration. With the two pedals
on their own scales (3 m/s^2 at +1, 8 at -1), a stochastic policy's noise braked on average, and the
Beta mean, which evaluation acts by, did not: trained policies relied on that braking behind the
truck and drove into it when evaluated (docs/rl.md, "Learning to drive").
Action[1] in [-1, 1]: steering command, a target front-wheel angle as a share of the angle available
at the current speed: the smaller of ``max_steer`` and the grip limit, the angle at which lateral
acceleration reaches ``max_lat_accel``. The target is reached at ``max_steer_rate``. Speeds are
clipped to [0, max_speed]: no reversing.

Why a share of the available angle: at 20 m/s grip allows 0.034 rad, 7% of ``max_steer``. Were the
command a share of ``max_steer``, every command beyond +-0.07 would steer as hard as grip allows, and
a policy would have to act within that sliver of its range to hold a lane (docs/rl.md, "Learning to drive").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hcrmp_data.errors import ConfigError


@dataclass(frozen=True)
class VehicleLimits:
    """Physical limits of the ego (a mid-size passenger car)."""

    length: float = 4.5  # m
    width: float = 1.8  # m
    wheelbase: float = 2.7  # m
    max_accel: float = 3.0  # m/s^2 at full throttle
    max_brake: float = 8.0  # m/s^2 at full brake (dry-road emergency braking)
    max_steer: float = 0.5  # rad front-wheel angle
    max_steer_rate: float = 0.8  # rad/s
    max_lat_accel: float = 5.0  # m/s^2
    max_speed: float = 35.0  # m/s

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not value > 0:
                raise ConfigError(f"VehicleLimits.{name} must be > 0, got {value}")


@dataclass
class EgoState:
    """The ego's pose (centre of its box) and motion."""

    x: float
    y: float
    heading: float  # rad, counter-clockwise from +x
    speed: float  # m/s
    steer: float = 0.0  # rad, current front-wheel angle
    accel: float = 0.0  # m/s^2, longitudinal, last step
    yaw_rate: float = 0.0  # rad/s, last step


def steer_limit(speed: float, limits: VehicleLimits) -> float:
    """The largest front-wheel angle at ``speed``: ``max_steer``, or less where grip limits it (rad)."""
    v_sq = max(speed * speed, 1e-6)
    return min(limits.max_steer, math.atan(limits.max_lat_accel * limits.wheelbase / v_sq))


def command_accel(throttle: float, limits: VehicleLimits) -> float:
    """The acceleration a longitudinal command asks for (m/s^2): one gain both ways, capped by the powertrain."""
    return min(throttle * limits.max_brake, limits.max_accel)


def step(state: EgoState, throttle: float, steer_cmd: float, dt: float, limits: VehicleLimits) -> EgoState:
    """Advance the ego by ``dt`` seconds under a normalised action (kinematic bicycle at the centre)."""
    accel = command_accel(throttle, limits)
    speed = min(max(state.speed + accel * dt, 0.0), limits.max_speed)
    accel = (speed - state.speed) / dt  # the acceleration that actually happened
    grip = steer_limit(speed, limits)
    target = steer_cmd * grip
    max_delta = limits.max_steer_rate * dt
    steer = state.steer + max(-max_delta, min(max_delta, target - state.steer))
    steer = max(-grip, min(grip, steer))
    v_mid = 0.5 * (state.speed + speed)
    beta = math.atan(0.5 * math.tan(steer))  # slip angle at the centre, rear axle at L/2
    yaw_rate = v_mid * math.sin(beta) / (0.5 * limits.wheelbase)
    heading_mid = state.heading + 0.5 * yaw_rate * dt
    return EgoState(
        x=state.x + v_mid * math.cos(heading_mid + beta) * dt,
        y=state.y + v_mid * math.sin(heading_mid + beta) * dt,
        heading=state.heading + yaw_rate * dt,
        speed=speed,
        steer=steer,
        accel=accel,
        yaw_rate=yaw_rate,
    )
