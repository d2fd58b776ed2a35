"""A scripted driver: IDM car-following plus a MOBIL-like lane change, on the env's observation.

It reads only the observation vector (so it runs inside vector envs and rollouts like any policy)
and answers with the same two normalised actions. Longitudinal: the Intelligent Driver Model
towards the nearest visible agent ahead in the target lane (pedestrians near the path and the end
of a dropping lane count as obstacles), braking up to the car's full brake. Lateral: pure-pursuit
steering to the target lane's centre. Lane change: to a neighbouring lane when IDM there is better
by ``politeness_threshold`` and the new follower would not have to brake harder than ``b_safe``;
forced towards the left when the current lane ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hcrmp_data.sim import observation as ob
from hcrmp_data.sim.kinematics import VehicleLimits, command_accel, steer_limit
from hcrmp_data.sim.scenarios import LANE_WIDTH
from hcrmp_data.sim.sumo import STEP_LENGTH

STATIC_GAP = 7.0  # m kept to a stopped obstacle or pedestrian, room to steer around it
STOP_BEFORE_LANE_END = 15.0  # m: room left to merge from a standstill
_N_HEAD = len(ob.EGO_FIELDS) + len(ob.ROAD_FIELDS) + len(ob.NAV_FIELDS)


@dataclass(frozen=True)
class IdmParams:
    """IDM and lane-change parameters of the scripted driver."""

    time_headway: float = 1.4  # s
    min_gap: float = 2.5  # m
    comfort_decel: float = 2.5  # m/s^2 (IDM's b)
    max_accel: float = 2.0  # m/s^2 (IDM's a)
    b_safe: float = 3.0  # m/s^2: the new follower must not need more than this
    lane_change_gain: float = 0.3  # m/s^2 advantage needed to change lanes
    lookahead_time: float = 1.2  # s, pure-pursuit lookahead


class ScriptedDriver:
    """Stateful per episode (the lane it is heading for): call ``reset()`` at every env reset."""

    def __init__(self, params: IdmParams | None = None, limits: VehicleLimits | None = None,
                 max_agents: int = ob.DEFAULT_MAX_AGENTS) -> None:
        self.p = params or IdmParams()
        self.limits = limits or VehicleLimits()
        self.max_agents = max_agents
        self.reset()

    def reset(self) -> None:
        self._target = 0  # target lane relative to the current lane (+1 = left)
        self._prev_offset: float | None = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.act(obs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """One action [throttle/brake, steering] in [-1, 1]^2 for a vector observation."""
        o = np.asarray(obs["vector"] if isinstance(obs, dict) else obs, dtype=np.float64)
        v = o[0] * 30.0
        heading_err = o[2]
        limit = o[5] * 30.0
        offset = o[6] * LANE_WIDTH / 2
        lane_index = round(o[9] * 3.0)
        num_lanes = round(o[10] * 3.0)
        lane_end = o[11] * 200.0
        agents = o[_N_HEAD:].reshape(self.max_agents, len(ob.AGENT_FEATURES)) * ob.AGENT_SCALE
        agents = agents[agents[:, 0] > 0.5]

        # keep the target lane relative to where the ego is now (lane ids change when it crosses a line)
        if self._prev_offset is not None:
            jump = offset - self._prev_offset
            if jump < -LANE_WIDTH / 2:
                self._target -= 1
            elif jump > LANE_WIDTH / 2:
                self._target += 1
        self._prev_offset = offset
        self._target = max(-1, min(1, self._target))
        changing = self._target != 0

        desired = limit
        lane_ends = lane_end < 199.0
        acc_here = self._idm(v, desired, self._leader(agents, 0, v), lane_end if lane_ends else None)
        if not changing:
            options = []
            if lane_index < num_lanes - 1:
                options.append(1)
            if lane_index > 0 and not lane_ends:
                options.append(-1)
            best, best_gain = 0, self.p.lane_change_gain
            urgency = lane_ends and lane_end < 120.0
            for side in options:
                if not self._safe(agents, side, v, self.p.b_safe * (1.6 if urgency else 1.0)):
                    continue
                gain = self._idm(v, desired, self._leader(agents, side, v), None) - acc_here
                if lane_ends and side == 1:
                    gain += 10.0  # the lane ends: merge at the first safe gap
                if gain > best_gain:
                    best, best_gain = side, gain
            self._target = best
        if self._target != 0:  # while changing lanes, creep past a stopped leader in the old lane
            acc = min(self._idm(v, desired, self._leader(agents, self._target, v), None),
                      self._idm(v, desired, self._leader(agents, 0, v), None, creep=True))
        else:
            acc = acc_here
        lateral_error = self._target * LANE_WIDTH - offset
        steer = self._pure_pursuit(v, lateral_error, heading_err)
        throttle = float(np.clip(acc / self.limits.max_brake, -1, 1))  # the inverse of command_accel's gain
        accel = command_accel(throttle, self.limits)
        speed_next = max(v + accel * STEP_LENGTH, 0.0)  # the speed at which the env grip-limits the angle
        steer_cmd = steer / steer_limit(speed_next, self.limits)  # the angle as a share of the available one
        return np.array([throttle, np.clip(steer_cmd, -1, 1)], dtype=np.float32)

    def _leader(self, agents: np.ndarray, side: int, v: float) -> tuple[float, float, bool] | None:
        """(gap, speed, is_static) of the nearest agent ahead in lane ``side``, pedestrians near the path too."""
        if len(agents) == 0:
            return None
        in_lane = agents[:, 5] == side
        ped_in_path = (agents[:, 7] > 0.5) & (np.abs(agents[:, 2] - side * LANE_WIDTH) < 2.8)
        ahead = (agents[:, 1] > 0) & (in_lane | ped_in_path)
        if not ahead.any():
            return None
        a = agents[ahead]
        gap = a[:, 1] - 0.5 * a[:, 6] - 0.5 * self.limits.length
        i = int(np.argmin(gap))
        return float(gap[i]), float(max(v + a[i, 3], 0.0)), bool(a[i, 8] > 0.5 or a[i, 7] > 0.5)

    def _safe(self, agents: np.ndarray, side: int, v: float, b_safe: float) -> bool:
        """MOBIL's safety criterion for moving into lane ``side`` now."""
        if len(agents) == 0:
            return True
        lane = agents[agents[:, 5] == side]
        for a in lane:
            gap_front = a[1] - 0.5 * a[6] - 0.5 * self.limits.length
            if a[1] >= 0:
                if gap_front < self.p.min_gap + 0.5 * v * 0.5:
                    return False
            else:
                gap = -a[1] - 0.5 * a[6] - 0.5 * self.limits.length
                if gap < self.p.min_gap:
                    return False
                follower_v = max(v + a[3], 0.0)
                if self._idm(follower_v, follower_v + 1.0, (gap, v, False), None) < -b_safe:
                    return False
        return True

    def _idm(self, v: float, v0: float, leader: tuple[float, float, bool] | None, stop_at: float | None,
             creep: bool = False) -> float:
        """IDM acceleration; stopped obstacles are kept at a larger gap so the car can steer around them."""
        p = self.p
        acc = p.max_accel * (1.0 - (v / max(v0, 0.1)) ** 4)
        obstacles = [leader] if leader else []
        if stop_at is not None:
            obstacles.append((stop_at - 0.5 * self.limits.length - STOP_BEFORE_LANE_END, 0.0, True))
        for gap, lead_v, static in obstacles:
            gap = max(gap, 0.1)
            s0 = 0.5 if creep else (STATIC_GAP if static else p.min_gap)
            closing = v * (v - lead_v) / (2 * math.sqrt(p.max_accel * p.comfort_decel))
            s_star = s0 + max(0.0, v * p.time_headway + closing)
            acc = min(acc, p.max_accel * (1.0 - (v / max(v0, 0.1)) ** 4 - (s_star / gap) ** 2))
        return max(acc, -self.limits.max_brake)

    def _pure_pursuit(self, v: float, lateral_error: float, heading_err: float) -> float:
        lookahead = max(8.0, self.p.lookahead_time * v)
        alpha = math.atan2(lateral_error, lookahead) - heading_err
        return math.atan2(2.0 * self.limits.wheelbase * math.sin(alpha), lookahead)
