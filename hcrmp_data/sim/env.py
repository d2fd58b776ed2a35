"""``HcrmpDrivingEnv``: one HCRMP driving condition as a Gymnasium env over a real SUMO simulation.

Per 0.1 s step: the action moves the ego through the kinematic bicycle model; the ego (and, when
it straddles two lanes, its shadow) is placed in SUMO with ``moveToXY`` + ``setPreviousSpeed`` so
SUMO's drivers know its true speed; SUMO advances its own traffic; agents near the ego are read from
one context subscription; collisions, off-road and visibility are decided by our exact geometry.

Episodes end with ``terminated`` on success (goal passed), collision or leaving the road, and with
``truncated`` at the time limit. ``info["rewards"]`` holds the safety/efficiency/comfort components;
the scalar reward is their weighted sum (``RewardWeights``). On the last step ``info["metrics"]``
holds the episode's SR/CR/AS/TD/TS/SV/AV and ``info["outcome"]`` says how it ended.
"""

from __future__ import annotations

import bisect
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from hcrmp_data.errors import HcrmpError
from hcrmp_data.paths import logs_dir, resolve_home
from hcrmp_data.sim import kinematics, observation
from hcrmp_data.sim.agents import agents_view
from hcrmp_data.sim.geometry import NO_LANE_END, road_geometry, visible_targets
from hcrmp_data.sim.metrics import EpisodeMetrics
from hcrmp_data.sim.networks import net_path
from hcrmp_data.sim.rewards import DEFAULT_WEIGHTS, RewardWeights, components
from hcrmp_data.sim.scenarios import (
    LANE_WIDTH,
    PARKED_SIZE,
    PEDESTRIAN_SIZE,
    SPECS,
    TrafficPlan,
    check_names,
    ego_start_pose,
    goal_x,
    make_plan,
    wrap_angle,
)
from hcrmp_data.sim.sumo import STEP_LENGTH, SumoSession, routes_file, sumo_options

OBSERVATION_MODES = ("vector", "vector+bev")
_PARKED_WINDOW = observation.SENSOR_RANGE + 5.0  # m: parked cars farther along x are never read
_CANDIDATES_PER_SLOT = 2  # visibility is decided for the 2K nearest agents (K observation slots)
_ACTION_TOLERANCE = 1e-6


class InvalidActionError(HcrmpError, ValueError):
    """An action outside the action space or not finite."""


class HcrmpDrivingEnv(gym.Env):
    """One of the four HCRMP driving conditions at one traffic density (see ``scenarios``)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, scenario: str = "overtaking", density: str = "medium",
                 reward_weights: Mapping[str, float] | RewardWeights | None = None,
                 observation_mode: str = "vector", max_agents: int = observation.DEFAULT_MAX_AGENTS,
                 log_dir: str | os.PathLike[str] | None = None, render_mode: str | None = None,
                 limits: kinematics.VehicleLimits | None = None, lane_shadow: bool = True) -> None:
        check_names(scenario, density)
        if observation_mode not in OBSERVATION_MODES:
            raise HcrmpError(f"unknown observation_mode {observation_mode!r}; choose one of {OBSERVATION_MODES}")
        if render_mode not in (None, "rgb_array"):
            raise HcrmpError(f"unknown render_mode {render_mode!r}; only 'rgb_array' is supported")
        self.scenario = scenario
        self.density = density
        self.spec_ = SPECS[scenario]
        if reward_weights is None:
            self.weights = DEFAULT_WEIGHTS
        elif isinstance(reward_weights, RewardWeights):
            self.weights = reward_weights
        else:
            self.weights = RewardWeights.from_mapping(reward_weights)
        self.observation_mode = observation_mode
        if not 1 <= int(max_agents) <= observation.MAX_AGENT_SLOTS:
            raise HcrmpError(f"max_agents must be in 1..{observation.MAX_AGENT_SLOTS}, got {max_agents}")
        self.max_agents = int(max_agents)
        self.render_mode = render_mode
        self.limits = limits or kinematics.VehicleLimits()
        self.lane_shadow = lane_shadow  # False only to demonstrate what the shadow prevents (tests)
        self._net = net_path(scenario)
        self._geometry = road_geometry(str(self._net))
        self._log_dir = Path(log_dir) if log_dir else logs_dir(resolve_home())
        self._session: SumoSession | None = None
        vec_space, self.action_space = observation.spaces(self.max_agents)
        if observation_mode == "vector":
            self.observation_space = vec_space
        else:
            bev = gym.spaces.Box(0, 255, shape=(3, observation.BEV_SIZE, observation.BEV_SIZE), dtype=np.uint8)
            self.observation_space = gym.spaces.Dict({"vector": vec_space, "bev": bev})
        self.plan: TrafficPlan | None = None
        self._last_frame: dict[str, Any] = {}
        self._parked_rows: list[tuple[float, ...]] = []
        self._parked_x: list[float] = []

    # ---- Gymnasium API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):  # noqa: ANN201
        super().reset(seed=seed)
        episode_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        if options and "plan" in options:  # a hand-made TrafficPlan (custom traffic, tests)
            plan = options["plan"]
            if not isinstance(plan, TrafficPlan) or plan.scenario != self.scenario:
                raise HcrmpError(f"options['plan'] must be a TrafficPlan for scenario {self.scenario!r}")
            episode_seed = plan.seed
        else:
            plan = make_plan(self.scenario, self.density, episode_seed)
        self.plan = plan
        if self._session is None:
            self._session = SumoSession()
        log_file = self._log_dir / f"sumo-{self.scenario}-{os.getpid()}.log"
        self._session.start(sumo_options(self._net, routes_file(self.scenario), plan.sumo_seed), log_file)

        x, y, heading = ego_start_pose(self.spec_, self._geometry.lane_point)
        self.ego = kinematics.EgoState(x, y, heading, self.spec_.ego_speed)
        self._session.populate(plan, self.spec_.ego_route, self._front(self.ego), self.ego.speed)
        self._goal_x = goal_x(plan)
        self._time = 0.0
        self._obstacle_shown = False
        self._ped_start: float | None = None
        self._ped_xy: tuple[float, float] | None = None
        self._ped_on_road = False
        self._parked_rows = [(px, py, 0.0, PARKED_SIZE[0] / 2, PARKED_SIZE[1] / 2, 0.0, 0.0, observation.KIND_STATIC)
                             for px, py in sorted(plan.parked)]
        self._parked_x = [r[0] for r in self._parked_rows]
        self._metrics = EpisodeMetrics(dt=STEP_LENGTH)
        self._prev_accel = 0.0
        self._done = False
        lane_pos, _ = self._geometry.locate(self.ego.x, self.ego.y)
        obs, frame = self._observe(lane_pos)
        info = {"episode_seed": episode_seed, "sumo_seed": plan.sumo_seed, "scenario": self.scenario,
                "density": self.density, "goal_x": self._goal_x}
        self._last_frame = frame
        return obs, info

    def step(self, action):  # noqa: ANN001, ANN201
        if self._session is None or self.plan is None:
            raise HcrmpError("call reset() before step()")
        if self._done:
            raise HcrmpError("the episode has ended: call reset() before stepping again")
        throttle, steer = self._check_action(action)
        prev = self.ego
        self.ego = ego = kinematics.step(prev, throttle, steer, STEP_LENGTH, self.limits)
        self._time += STEP_LENGTH
        lane_pos, on_road = self._geometry.locate(ego.x, ego.y)

        session = self._session
        if on_road:
            session.move_ego(*self._front(ego), ego.speed)
            if self.lane_shadow:
                session.move_shadow(self._shadow_pose(ego, lane_pos), ego.speed)
        self._update_pedestrian()
        self._update_obstacle()
        session.insert_due(self._time)
        session.step()

        obs, frame = self._observe(lane_pos)
        collided = frame["collided"]
        reached = ego.x >= self._goal_x
        success = reached and on_road and not collided
        if collided:
            outcome = "collision"
        elif not on_road:
            outcome = "off_road"
        elif success:
            outcome = "success"
        else:
            outcome = "running"
        terminated = outcome != "running"
        truncated = not terminated and self._time >= self.spec_.time_limit - 1e-9
        if truncated:
            outcome = "timeout"

        jerk = (ego.accel - self._prev_accel) / STEP_LENGTH
        self._prev_accel = ego.accel
        rewards = components(collided=collided, off_road=not on_road, success=success, risk=frame["risk"],
                             progress=ego.x - prev.x, speed_limit=self.spec_.speed_limit, dt=STEP_LENGTH,
                             accel=ego.accel, jerk=jerk, lat_accel=ego.speed * ego.yaw_rate)
        reward = self.weights.combine(rewards)
        self._metrics.add(ego.speed, ego.accel, 0.5 * (prev.speed + ego.speed) * STEP_LENGTH)
        info: dict[str, Any] = {"rewards": rewards, "outcome": outcome, "time": self._time}
        if collided:
            info["collided_with"] = frame["collided_with"]
        if terminated or truncated:
            self._done = True
            self._metrics.outcome = outcome
            info["metrics"] = self._metrics.summary()
            info["sumo_collisions"] = sorted(session.sumo_collisions())
        self._last_frame = frame
        return obs, float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """RGB bird's-eye view of the last step (road grey, vehicles blue, others red, ego white)."""
        if self.render_mode != "rgb_array" or not self._last_frame:
            return None
        bev = self._last_frame["bev"]
        if bev is None:
            bev = self._bev(self._last_frame["boxes"], self._last_frame["kinds"], self._last_frame["visible"])
        img = np.zeros((observation.BEV_SIZE, observation.BEV_SIZE, 3), dtype=np.uint8)
        img[bev[0] > 0] = (90, 90, 90)
        img[bev[1] > 0] = (40, 110, 230)
        img[bev[2] > 0] = (230, 60, 40)
        r = observation.BEV_EGO_ROW
        half = int(self.limits.length / 2 / observation.BEV_RES)
        c0 = observation.BEV_SIZE // 2
        img[r - half : r + half, c0 - 1 : c0 + 1] = (255, 255, 255)
        return img

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None
        super().close()

    # ---- internals -------------------------------------------------------------------------------
    def _check_action(self, action: Any) -> tuple[float, float]:
        if isinstance(action, np.ndarray) and action.shape == (2,):  # the common case, without numpy calls
            a0, a1 = action.tolist()
            if math.isfinite(a0) and math.isfinite(a1) and abs(a0) <= 1.0 and abs(a1) <= 1.0:
                return float(a0), float(a1)
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,):
            raise InvalidActionError(f"action must have 2 values (throttle/brake, steering), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise InvalidActionError(f"action contains NaN or infinity: {a.tolist()}")
        if np.any(np.abs(a) > 1.0 + _ACTION_TOLERANCE):
            raise InvalidActionError(f"action {a.tolist()} is outside the action space [-1, 1]^2")
        return float(min(max(a[0], -1.0), 1.0)), float(min(max(a[1], -1.0), 1.0))

    def _front(self, ego: kinematics.EgoState) -> tuple[float, float, float]:
        half = 0.5 * self.limits.length
        return ego.x + half * math.cos(ego.heading), ego.y + half * math.sin(ego.heading), ego.heading

    def _shadow_pose(self, ego: kinematics.EgoState, lane_pos) -> tuple[float, float, float] | None:  # noqa: ANN001
        """Front pose in the neighbouring lane the ego's box reaches into, or None."""
        reach = abs(lane_pos.offset) + 0.5 * self.limits.width - 0.5 * lane_pos.width
        if reach <= 0.0:
            return None
        side = 1 if lane_pos.offset > 0 else -1
        target_index = lane_pos.index + side
        if not 0 <= target_index < lane_pos.num_lanes:
            return None
        front_x, front_y, _ = self._front(ego)
        lane_h = lane_pos.heading
        shift = side * lane_pos.width - lane_pos.offset  # from the ego to the neighbour lane centre
        return (front_x - shift * math.sin(lane_h), front_y + shift * math.cos(lane_h), lane_h)

    def _update_pedestrian(self) -> None:
        ped = self.plan.pedestrian if self.plan else None
        if ped is None:
            return
        if self._ped_start is None:
            ego_front = self.ego.x + 0.5 * self.limits.length
            if (ped.x - ego_front) <= ped.trigger_ttc * max(self.ego.speed, 1.0):
                self._ped_start = self._time
            self._ped_xy = (ped.x, ped.y_start)
            return
        y = min(ped.y_start + ped.speed * (self._time - self._ped_start), ped.y_end)
        self._ped_xy = (ped.x, y)
        on_carriageway = 0.0 <= y <= self.spec_.main_lanes * LANE_WIDTH
        if on_carriageway:
            self._session.move_pedestrian_proxy(self._ped_xy)
        elif self._ped_on_road:
            self._session.park_pedestrian_proxy()
        self._ped_on_road = on_carriageway

    def _update_obstacle(self) -> None:
        obs_plan = self.plan.obstacle if self.plan else None
        if obs_plan is None or self._obstacle_shown:
            return
        distance = obs_plan.x - (self.ego.x + 0.5 * self.limits.length)
        if distance <= obs_plan.reveal_ttc * max(self.ego.speed, 1.0) or distance <= obs_plan.reveal_min_distance:
            self._session.reveal_obstacle(obs_plan.x, obs_plan.lane_y)
            self._obstacle_shown = True

    def _observe(self, lane_pos) -> tuple[Any, dict[str, Any]]:  # noqa: ANN001
        """Observation and the step's agent frame; scalar Python where N is small, numpy for sight lines."""
        ego = self.ego
        ids, rows = self._session.agent_rows()
        n_sumo = len(rows)
        lo = 0
        if self._parked_x:
            lo = bisect.bisect_left(self._parked_x, ego.x - _PARKED_WINDOW)
            rows += self._parked_rows[lo : bisect.bisect_right(self._parked_x, ego.x + _PARKED_WINDOW)]
        if self._ped_xy is not None:
            px, py = self._ped_xy
            walking = self._ped_start is not None and py < self.plan.pedestrian.y_end
            rows.append((px, py, math.pi / 2, PEDESTRIAN_SIZE[0] / 2, PEDESTRIAN_SIZE[1] / 2, 0.0,
                         self.plan.pedestrian.speed if walking else 0.0, observation.KIND_PEDESTRIAN))

        eye_x = ego.x + observation.EYE_FORWARD * math.cos(ego.heading)
        eye_y = ego.y + observation.EYE_FORWARD * math.sin(ego.heading)
        ego_box = (ego.x, ego.y, ego.heading, 0.5 * self.limits.length, 0.5 * self.limits.width)
        # sight lines for the 2K nearest agents, against every box nearer than the farthest of them;
        # the observation needs only the K nearest visible ones: the rest waits until asked for
        hits, candidates, occluders, n_seen, visible_rows, feats, lead = agents_view(
            rows, (eye_x, eye_y), ego_box, (ego.x, ego.y, ego.heading, ego.speed, lane_pos.heading, lane_pos.offset),
            _CANDIDATES_PER_SLOT * self.max_agents, self.max_agents)
        sight_lines = ((eye_x, eye_y), occluders, candidates, n_seen) if n_seen < len(candidates) else None
        risk = 0.0 if lead is None else _risk(*lead, self.limits.length)
        if lane_pos.to_lane_end < NO_LANE_END:  # the end of the ego's lane is an obstacle ahead too
            risk = max(risk, _ttc_risk(lane_pos.to_lane_end / max(ego.speed, 1e-3)))
        heading_error = wrap_angle(ego.heading - lane_pos.heading)
        w = lane_pos.width
        road = (
            lane_pos.offset,
            (lane_pos.num_lanes - 1 - lane_pos.index) * w + 0.5 * w - lane_pos.offset,
            lane_pos.index * w + 0.5 * w + lane_pos.offset,
            float(lane_pos.index),
            float(lane_pos.num_lanes),
            lane_pos.to_lane_end,
        )
        nav = (self._goal_x - ego.x, max(0.0, 1.0 - self._time / self.spec_.time_limit))
        ego_part = (ego.speed, ego.accel, heading_error, ego.yaw_rate, ego.steer, self.spec_.speed_limit)
        vec = observation.vector(ego_part, road, nav, feats, self.max_agents)
        frame = _Frame(
            collided=bool(hits),
            collided_with=[_agent_name(ids, n_sumo, lo, i, rows[i][7]) for i in hits],
            risk=risk,
            rows=rows,
            ids=ids,
            parked_offset=lo,
            nearest_visible=visible_rows,
            sight_lines=sight_lines,
        )
        if self.observation_mode == "vector+bev":
            frame["bev"] = self._bev(frame["boxes"], frame["kinds"], frame["visible"])
            return {"vector": vec, "bev": frame["bev"]}, frame
        return vec, frame

    def _bev(self, boxes: np.ndarray, kinds: np.ndarray, visible: np.ndarray) -> np.ndarray:
        return observation.bev_raster(self.ego.x, self.ego.y, self.ego.heading, self._geometry.on_road_points,
                                      boxes[visible], kinds[visible])

    # ---- introspection used by tests and tools -----------------------------------------------------
    def visible_agent_kinds(self) -> list[int]:
        """Kinds of the agents in the last observation (KIND_* constants), nearest first."""
        frame = self._last_frame
        return [int(frame["rows"][i][7]) for i in frame["visible_rows"]] if frame else []

    def agent_snapshot(self) -> dict[str, Any]:
        """Every agent the last observation was computed from, in the env's row order: ``ids``,
        ``kinds`` (KIND_*), ``boxes`` [N, 5] (cx, cy, heading, half_length, half_width), ``speeds`` (m/s)
        and ``visible`` (in the observation). What rollouts log and renders draw."""
        frame = self._last_frame
        if not frame:
            raise HcrmpError("call reset() before agent_snapshot()")
        rows, n_sumo = frame["rows"], len(frame["ids"])
        ids = [_agent_name(frame["ids"], n_sumo, frame["parked_offset"], i, rows[i][7]) for i in range(len(rows))]
        vel = frame["vel"]
        return {"ids": ids, "kinds": frame["kinds"], "boxes": frame["boxes"], "speeds": np.hypot(vel[:, 0], vel[:, 1]),
                "visible": frame["visible"]}

    def pedestrian_position(self) -> tuple[float, float] | None:
        """Where the scripted pedestrian is (None before the episode has one)."""
        return self._ped_xy


def _agent_name(sumo_ids: list[str], n_sumo: int, parked_offset: int, row: int, kind: int) -> str:
    """Name of row ``row`` of the step's agent rows (SUMO vehicles, then parked cars, then the pedestrian)."""
    if row < n_sumo:
        return sumo_ids[row]
    return "pedestrian" if kind == observation.KIND_PEDESTRIAN else f"parked.{parked_offset + row - n_sumo}"


class _Frame(dict):
    """The last step's agents. Array views (boxes, kinds, visible, vel) and the visibility of candidates
    beyond the K nearest visible ones are worked out only when asked for: by the renderer, the
    bird's-eye raster, rollouts and tests, never on the plain vector path."""

    def __missing__(self, key: str) -> Any:
        rows = self["rows"]
        if key == "boxes":
            value: Any = np.array([r[:5] for r in rows], dtype=np.float64).reshape(-1, 5)
        elif key == "vel":
            value = np.array([r[5:7] for r in rows], dtype=np.float64).reshape(-1, 2)
        elif key == "kinds":
            value = np.array([r[7] for r in rows], dtype=np.int64)
        elif key == "visible":
            value = np.zeros(len(rows), dtype=bool)
            value[self["visible_rows"]] = True
        elif key == "visible_rows":  # every visible candidate: the nearest ones, then those not yet decided
            value = self["nearest_visible"]
            if self["sight_lines"] is not None:
                eye, occluders, targets, start = self["sight_lines"]
                boxes = [self["rows"][i] for i in occluders]
                rest = visible_targets(eye, boxes, len(targets), start=start)
                value = value + [i for i, v in zip(targets[start:], rest, strict=True) if v]
        elif key == "bev":
            value = None
        else:
            raise KeyError(key)
        self[key] = value
        return value


def _risk(dx: float, dvx: float, length: float, ego_length: float) -> float:
    """clip((2 s - TTC) / 2 s, 0, 1) for the agent the ego closes on (``agent_features``'s lead: the nearest
    visible agent ahead in the ego lane, or a pedestrian within 2.5 m of the ego's line)."""
    closing = -dvx
    if closing <= 0.1:
        return 0.0
    return _ttc_risk(max(dx - 0.5 * length - 0.5 * ego_length, 0.0) / closing)


def _ttc_risk(ttc: float) -> float:
    """clip((2 s - TTC) / 2 s, 0, 1): 0 beyond 2 s to contact, 1 at contact."""
    return min(max((2.0 - ttc) / 2.0, 0.0), 1.0)
