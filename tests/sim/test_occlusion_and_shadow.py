"""Two design decisions tested for real in SUMO: the hidden pedestrian, and the ego's lane shadow."""

from __future__ import annotations

import numpy as np

from hcrmp_data.sim.observation import AGENT_FEATURES, KIND_PEDESTRIAN, obs_size
from hcrmp_data.sim.scenarios import TrafficPlan, VehiclePlan

PED = AGENT_FEATURES.index("is_pedestrian")


def _pedestrian_in_obs(obs: np.ndarray) -> bool:
    agents = obs[14:obs_size()].reshape(-1, len(AGENT_FEATURES))
    return bool(np.any((agents[:, 0] > 0) & (agents[:, PED] > 0)))


def test_pedestrian_is_absent_until_the_line_of_sight_clears(make) -> None:  # noqa: ANN001
    env = make("occluded_pedestrian", "low")
    obs, _ = env.reset(seed=5)
    seen_hidden, seen_on_road = [], []
    for _ in range(300):
        obs, _, terminated, truncated, _ = env.step(np.array([0.0, 0.0], dtype=np.float32))  # coast in lane 0
        px, py = env.pedestrian_position()
        if py < -0.8:  # its box wholly beside the parked car in front of it (left side at y = -0.3)
            seen_hidden.append(_pedestrian_in_obs(obs))
        elif py > 1.0:  # out on the carriageway in front of the ego
            seen_on_road.append(_pedestrian_in_obs(obs))
            assert KIND_PEDESTRIAN in env.visible_agent_kinds()
        if terminated or truncated or len(seen_on_road) > 3:
            break
    assert seen_hidden and not any(seen_hidden), "an occluded pedestrian leaked into the observation"
    assert seen_on_road and all(seen_on_road), "a pedestrian in plain view is missing from the observation"


def _plan_with_fast_car_behind() -> TrafficPlan:
    """Ego in lane 0 at x=150; one car in lane 1, 40 m behind, wanting 24 m/s."""
    car = VehiclePlan("bg.1.0", "car", "main", 1, 112.0, 24.0, 0.96)
    return TrafficPlan("overtaking", "low", 0, 42, (car,))


def _straddle(env) -> tuple[bool, float]:  # noqa: ANN001
    """Drive slowly with the ego's box 1.2 m into lane 1; return (collided, the car's lowest speed)."""
    env.reset(options={"plan": _plan_with_fast_car_behind()})
    from hcrmp_data.sim.sumo import _libsumo

    ls = _libsumo()
    lowest = 99.0
    for step in range(200):
        ego = env.ego
        target_y = 1.6 + 1.5  # lane 0 centre + 1.5 m: the box reaches 0.8 m into lane 1
        steer = np.clip(0.4 * (target_y - ego.y) - 2.0 * ego.heading, -1, 1)
        throttle = np.clip((8.0 - ego.speed) * 0.5, -1, 1)  # hold 8 m/s
        _, _, terminated, truncated, info = env.step(np.array([throttle, steer], dtype=np.float32))
        if "bg.1.0" in ls.vehicle.getIDList() and step > 20:
            lowest = min(lowest, ls.vehicle.getSpeed("bg.1.0"))
        if terminated or truncated:
            return info["outcome"] == "collision", lowest
    return False, lowest


def test_traffic_brakes_for_an_ego_straddling_two_lanes(make) -> None:  # noqa: ANN001
    collided, lowest = _straddle(make("overtaking", "low"))
    assert not collided
    assert lowest < 9.0  # the car in lane 1 slowed to the ego's speed instead of driving through


def test_without_the_shadow_the_overlap_is_caught_not_silent(make) -> None:  # noqa: ANN001
    # SUMO puts the ego in lane 0 only, so the lane-1 car drives on; our geometry reports the crash.
    collided, _ = _straddle(make("overtaking", "low", lane_shadow=False))
    assert collided
