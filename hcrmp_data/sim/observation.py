"""The raw state of the paper in SUMO terms: a flat float32 vector, and an optional bird's-eye raster.

Vector layout (``OBS_FIELDS`` names every entry; all values are normalised and clipped to [-5, 5]):

    ego (6)     speed/30, accel/4, heading error to the lane (rad), yaw rate/0.5, steering angle/0.5,
                speed limit/30
    road (6)    lateral offset from the lane centre/(w/2), distance to the left road edge/10,
                distance to the right road edge/10, lane index/3, lanes on this road/3,
                distance to where the lane ends (ramp end)/200 (1.0 = does not end within 200 m)
    nav (2)     distance to the goal/500, share of the time limit left
    agents      K slots (default 10), the nearest *visible* agents first, 9 values each:
                present (1/0 mask), dx/50, dy/10 (ego frame: x forward, y left, centre to centre),
                dvx/20, dvy/5 (relative velocity, ego frame), lane offset from the ego lane/2
                (-2..2 lanes, left positive), length/10, is_pedestrian, is_static (parked or stopped)

An agent hidden behind another box (geometric occlusion from the driver's eye) or beyond
``SENSOR_RANGE`` is absent. The raster (``observation="vector+bev"``) is uint8 [3, 64, 64],
ego-centred and forward-up at 0.75 m per cell (48 m x 48 m, the ego at row 48): channel 0 road
surface, 1 visible vehicles, 2 visible pedestrians and static obstacles.
"""

from __future__ import annotations

import math

import numpy as np

from hcrmp_data.sim import native
from hcrmp_data.sim.scenarios import LANE_WIDTH

SENSOR_RANGE = 75.0  # m from the driver's eye
EYE_FORWARD = 0.75  # m ahead of the box centre (driver's seat)
DEFAULT_MAX_AGENTS = 10
AGENT_FEATURES = ("present", "dx", "dy", "dvx", "dvy", "dlane", "length", "is_pedestrian", "is_static")
EGO_FIELDS = ("speed", "accel", "heading_error", "yaw_rate", "steer", "speed_limit")
ROAD_FIELDS = ("lane_offset", "left_edge", "right_edge", "lane_index", "num_lanes", "lane_end")
NAV_FIELDS = ("goal_distance", "time_left")
OBS_CLIP = 5.0
AGENT_SCALE = np.array([1.0, 50.0, 10.0, 20.0, 5.0, 2.0, 10.0, 1.0, 1.0])

KIND_VEHICLE, KIND_PEDESTRIAN, KIND_STATIC = 0, 1, 2

BEV_SIZE = 64
BEV_RES = 0.75  # m per cell
BEV_EGO_ROW = 48


def obs_fields(max_agents: int = DEFAULT_MAX_AGENTS) -> list[str]:
    """Name of every entry of the vector observation, in order."""
    agents = [f"agent{k}.{f}" for k in range(max_agents) for f in AGENT_FEATURES]
    return [*(f"ego.{f}" for f in EGO_FIELDS), *(f"road.{f}" for f in ROAD_FIELDS),
            *(f"nav.{f}" for f in NAV_FIELDS), *agents]


def obs_size(max_agents: int = DEFAULT_MAX_AGENTS) -> int:
    """Length of the vector observation."""
    return len(EGO_FIELDS) + len(ROAD_FIELDS) + len(NAV_FIELDS) + len(AGENT_FEATURES) * max_agents


def spaces(max_agents: int = DEFAULT_MAX_AGENTS) -> tuple[object, object]:
    """The env's vector observation space and its action space (throttle/brake, steer in [-1, 1]).

    One definition for the env and for anything that describes its data without starting SUMO
    (the Minari export).
    """
    import gymnasium as gym

    vector = gym.spaces.Box(-OBS_CLIP, OBS_CLIP, shape=(obs_size(max_agents),), dtype=np.float32)
    return vector, gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


def agent_features(ego_x: float, ego_y: float, ego_heading: float, ego_speed: float, lane_heading: float,
                   lane_offset: float, rows: list[tuple[float, ...]]
                   ) -> tuple[list[float], tuple[float, float, float] | None]:
    """The 9 unnormalised features of each agent row (cx, cy, heading, hl, hw, vx, vy, kind), flattened,
    and (dx, dvx, length) of the first row ahead in the ego lane or a pedestrian within 2.5 m of the
    ego's line (the agent the ego closes on, for the risk term), or None.

    Plain Python over at most K rows: cheaper than numpy's per-call overhead at this size. The env's C
    kernel (``_native.c``, ``features``) computes the same floats, bit for bit.
    """
    c, s = math.cos(ego_heading), math.sin(ego_heading)
    lc, ls = math.cos(lane_heading), math.sin(lane_heading)
    evx, evy = ego_speed * c, ego_speed * s
    out: list[float] = []
    lead = None
    for cx, cy, _, hl, _, vx, vy, kind in rows:
        rx, ry = cx - ego_x, cy - ego_y
        rvx, rvy = vx - evx, vy - evy
        dx = rx * c + ry * s
        dy = ry * c - rx * s
        dvx = rvx * c + rvy * s
        lanes = round((ry * lc - rx * ls + lane_offset) / LANE_WIDTH)  # lateral offset in lanes, left positive
        if lanes > 2:
            lanes = 2
        elif lanes < -2:
            lanes = -2
        length = 2.0 * hl
        pedestrian = kind == KIND_PEDESTRIAN
        out += (1.0, dx, dy, dvx, rvy * c - rvx * s, float(lanes), length, 1.0 if pedestrian else 0.0,
                1.0 if kind == KIND_STATIC else 0.0)
        if lead is None and dx > 0 and (lanes == 0 or (pedestrian and abs(dy) < 2.5)):
            lead = (dx, dvx, length)
    return out, lead


def vector(ego_part: tuple[float, ...], road_part: tuple[float, ...], nav_part: tuple[float, float],
           agents_flat: list[float], max_agents: int) -> np.ndarray:
    """Assemble the normalised float32 vector, clipped to [-5, 5], from its parts (agents nearest first).

    The C kernel when built (``native``), else ``vector_py``: the same float32 values, bit for bit.
    """
    kernels = native.c
    if kernels is None:
        return vector_py(ego_part, road_part, nav_part, agents_flat, max_agents)
    out = np.empty(_N_HEAD + 9 * max_agents, dtype=np.float32)
    return kernels.fill_vector(out, _SCALES[max_agents], ego_part + road_part + nav_part, _HEAD_DIVISORS,
                               agents_flat, OBS_CLIP)


def vector_py(ego_part: tuple[float, ...], road_part: tuple[float, ...], nav_part: tuple[float, float],
              agents_flat: list[float], max_agents: int) -> np.ndarray:
    """``vector`` in plain Python and numpy (the reference of the C kernel)."""
    values = [
        ego_part[0] / 30.0, ego_part[1] / 4.0, ego_part[2], ego_part[3] / 0.5, ego_part[4] / 0.5,
        ego_part[5] / 30.0,
        road_part[0] / (LANE_WIDTH / 2), road_part[1] / 10.0, road_part[2] / 10.0, road_part[3] / 3.0,
        road_part[4] / 3.0, road_part[5] / 200.0,
        nav_part[0] / 500.0, nav_part[1],
    ]
    slots = 9 * max_agents
    values += agents_flat[:slots]
    values += _ZEROS[: _N_HEAD + slots - len(values)]
    obs = np.array(values, dtype=np.float32)  # each value rounded to float32 once, then scaled in float32
    obs *= _SCALES[max_agents]
    return obs.clip(-OBS_CLIP, OBS_CLIP, out=obs)


_N_HEAD = len(EGO_FIELDS) + len(ROAD_FIELDS) + len(NAV_FIELDS)
# what vector_py divides each head value by (1.0 where it does not divide: x / 1.0 is x, bit for bit)
_HEAD_DIVISORS = (30.0, 4.0, 1.0, 0.5, 0.5, 30.0, LANE_WIDTH / 2, 10.0, 10.0, 3.0, 3.0, 200.0, 500.0, 1.0)
MAX_AGENT_SLOTS = 64
_AGENT_INV_SCALE = np.tile(1.0 / AGENT_SCALE, MAX_AGENT_SLOTS).astype(np.float32)
_SCALES = {k: np.concatenate([np.ones(_N_HEAD, dtype=np.float32), _AGENT_INV_SCALE[: 9 * k]])
           for k in range(1, MAX_AGENT_SLOTS + 1)}  # float32 factors of a whole vector (1 for the head)
_ZEROS = [0.0] * (9 * MAX_AGENT_SLOTS)


_BEV_GRID: np.ndarray | None = None


def _bev_grid() -> np.ndarray:
    global _BEV_GRID
    if _BEV_GRID is None:
        rows, cols = np.mgrid[0:BEV_SIZE, 0:BEV_SIZE]
        forward = (BEV_EGO_ROW - rows + 0.5) * BEV_RES
        left = (BEV_SIZE / 2 - cols - 0.5) * BEV_RES
        _BEV_GRID = np.stack([forward.ravel(), left.ravel()], axis=1)
    return _BEV_GRID


def bev_raster(ego_x: float, ego_y: float, heading: float, on_road_fn, boxes: np.ndarray,  # noqa: ANN001
               kinds: np.ndarray) -> np.ndarray:
    """The bird's-eye raster [3, 64, 64] uint8 (0 or 255) around the ego; see module docstring."""
    grid = _bev_grid()
    c, s = math.cos(heading), math.sin(heading)
    wx = ego_x + grid[:, 0] * c - grid[:, 1] * s
    wy = ego_y + grid[:, 0] * s + grid[:, 1] * c
    out = np.zeros((3, BEV_SIZE * BEV_SIZE), dtype=np.uint8)
    out[0] = on_road_fn(wx, wy) * 255
    if len(boxes):
        bc = np.cos(boxes[:, 2])
        bs = np.sin(boxes[:, 2])
        dx = wx[:, None] - boxes[:, 0]
        dy = wy[:, None] - boxes[:, 1]
        inside = (np.abs(dx * bc + dy * bs) <= boxes[:, 3]) & (np.abs(-dx * bs + dy * bc) <= boxes[:, 4])
        vehicles = kinds == KIND_VEHICLE
        out[1] = np.any(inside[:, vehicles], axis=1) * 255
        out[2] = np.any(inside[:, ~vehicles], axis=1) * 255
    return out.reshape(3, BEV_SIZE, BEV_SIZE)
