"""The four HCRMP driving conditions at three traffic densities, as seeded traffic plans.

Everything random in an episode is drawn here from one seed (spawn positions, desired speeds,
inflow times, trigger times), so an episode is fully determined by (scenario, density, seed);
SUMO gets its own explicit ``--seed`` derived from the same seed.

Densities (vehicles per km per lane, and desired speed as a fraction of the speed limit):

    low     8 veh/km/lane, 0.85-1.00 x limit   (free flow)
    medium 20 veh/km/lane, 0.75-0.95 x limit   (synchronised flow)
    high   35 veh/km/lane, 0.55-0.80 x limit   (dense, slower traffic)

All roads run along +x; lane 0 is the rightmost lane (SUMO's convention), lane width 3.2 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hcrmp_data.errors import ConfigError
from hcrmp_data.names import DENSITIES, SCENARIOS
from hcrmp_data.seeding import derive_seed, rng

LANE_WIDTH = 3.2


@dataclass(frozen=True)
class Density:
    """A traffic density class."""

    veh_per_km_per_lane: float  # initial and inflow density
    speed_fraction: tuple[float, float]  # desired speed range, as a fraction of the speed limit


DENSITY_TABLE: dict[str, Density] = {
    "low": Density(8.0, (0.85, 1.00)),
    "medium": Density(20.0, (0.75, 0.95)),
    "high": Density(35.0, (0.55, 0.80)),
}

VEHICLE_SIZE = {"car": (4.5, 1.8), "truck": (10.0, 2.4), "obstacle": (4.5, 1.8), "pedestrian_proxy": (0.6, 0.6)}
PARKED_SIZE = (4.5, 1.8)
PEDESTRIAN_SIZE = (0.5, 0.5)


@dataclass(frozen=True)
class VehiclePlan:
    """A background vehicle SUMO drives, inserted at reset or later at the road start."""

    vid: str
    vtype: str
    route: str
    lane: int
    pos: float  # front-bumper position along the first edge of its route (m)
    speed: float  # insertion speed (m/s)
    speed_factor: float  # desired speed = speed_factor x lane speed limit
    depart_time: float = 0.0  # s; 0 = at reset
    lane_changes: bool = True  # False for the slow vehicle that must be overtaken


@dataclass(frozen=True)
class ObstaclePlan:
    """A stopped vehicle that appears in the ego lane when the ego is ``reveal_ttc`` seconds away."""

    x: float  # rear-bumper x of the obstacle
    lane_y: float
    reveal_ttc: float  # s
    reveal_min_distance: float  # m: appears at the latest when the ego is this close


@dataclass(frozen=True)
class PedestrianPlan:
    """A pedestrian who steps out from behind a parked car, scripted (see env docs)."""

    x: float
    y_start: float
    y_end: float
    speed: float  # walking speed, m/s
    trigger_ttc: float  # starts walking when the ego front is this many seconds away


@dataclass(frozen=True)
class TrafficPlan:
    """Everything an episode needs beyond the network, drawn from one seed."""

    scenario: str
    density: str
    seed: int
    sumo_seed: int
    vehicles: tuple[VehiclePlan, ...]
    parked: tuple[tuple[float, float], ...] = ()  # parked car centres (x, y), heading +x
    obstacle: ObstaclePlan | None = None
    pedestrian: PedestrianPlan | None = None


@dataclass(frozen=True)
class ScenarioSpec:
    """Static description of a driving condition (documented in the README)."""

    name: str
    speed_limit: float  # m/s on the main road
    road_length: float  # m, length of the main road
    main_lanes: int
    ego_route: str
    ego_start: tuple[float, float, float]  # centre x, y, heading (rad)
    ego_speed: float  # m/s at reset
    goal_x: float  # success when the ego centre passes this x
    time_limit: float  # s; then the episode is truncated
    description: str = ""
    inflow_lanes: tuple[int, ...] = field(default=(0, 1))


def _lane_y(index: int) -> float:
    return LANE_WIDTH * (index + 0.5)


SPECS: dict[str, ScenarioSpec] = {
    "overtaking": ScenarioSpec(
        name="overtaking",
        speed_limit=25.0,
        road_length=1600.0,
        main_lanes=2,
        ego_route="main",
        ego_start=(150.0, _lane_y(0), 0.0),
        ego_speed=12.0,
        goal_x=750.0,
        time_limit=50.0,
        description="Two-lane one-way road; a slow truck (7-10 m/s) ahead in the ego lane, faster traffic "
        "beside. Staying behind it cannot reach the goal in time: the ego must overtake.",
    ),
    "merging": ScenarioSpec(
        name="merging",
        speed_limit=25.0,
        road_length=1300.0,
        main_lanes=2,
        ego_route="ramp",
        ego_start=(0.0, 0.0, 0.0),  # placed on the ramp from the network geometry
        ego_speed=14.0,
        goal_x=650.0,
        time_limit=40.0,
        description="On-ramp joining a two-lane motorway; the acceleration lane ends at x=446 m: the ego "
        "must find a gap and merge before it ends.",
    ),
    "trilemma": ScenarioSpec(
        name="trilemma",
        speed_limit=22.22,
        road_length=1200.0,
        main_lanes=3,
        ego_route="main",
        ego_start=(120.0, _lane_y(1), 0.0),
        ego_speed=18.0,
        goal_x=0.0,  # obstacle-relative, see plan
        time_limit=35.0,
        description="Three lanes; a stopped vehicle appears ahead in the ego's middle lane 1.0-2.2 s away "
        "while both neighbouring lanes carry traffic: brake, swerve left or swerve right.",
        inflow_lanes=(0, 1, 2),
    ),
    "occluded_pedestrian": ScenarioSpec(
        name="occluded_pedestrian",
        speed_limit=13.89,
        road_length=800.0,
        main_lanes=2,
        ego_route="main",
        ego_start=(80.0, _lane_y(0), 0.0),
        ego_speed=10.0,
        goal_x=0.0,  # pedestrian-relative, see plan
        time_limit=30.0,
        description="Urban two-lane street with cars parked at the right curb; a pedestrian steps out "
        "from behind one when the ego is 1.5-2.8 s away and is hidden until the line of sight clears.",
    ),
}

# scenario-specific constants
MERGE_RAMP_START_S = 70.0  # ego start, metres along the ramp lane
TRILEMMA_OBSTACLE_X = (260.0, 320.0)
TRILEMMA_REVEAL_TTC = (1.0, 2.2)
PED_X = (190.0, 230.0)
PED_TRIGGER_TTC = (1.5, 2.8)
PED_SPEED = (1.2, 1.8)
PARKED_Y = -1.2  # parked cars' centre line on the curb strip y in [-2.4, 0]


def check_names(scenario: str, density: str) -> None:
    """Raise a ConfigError naming the bad value and the valid ones."""
    if scenario not in SPECS:
        raise ConfigError(f"unknown scenario {scenario!r}; choose one of: {', '.join(SCENARIOS)}")
    if density not in DENSITY_TABLE:
        raise ConfigError(f"unknown density {density!r}; choose one of: {', '.join(DENSITIES)}")


def goal_x(plan: TrafficPlan) -> float:
    """The x the ego centre must pass for success."""
    if plan.obstacle is not None:
        return plan.obstacle.x + 60.0
    if plan.pedestrian is not None:
        return plan.pedestrian.x + 80.0
    return SPECS[plan.scenario].goal_x


def make_plan(scenario: str, density: str, seed: int) -> TrafficPlan:
    """Draw the traffic plan of one episode from ``seed``."""
    check_names(scenario, density)
    spec = SPECS[scenario]
    dens = DENSITY_TABLE[density]
    g = rng(seed, "traffic", scenario, density)
    sumo_seed = derive_seed(seed, "sumo", scenario, density)
    ego_x = spec.ego_start[0]
    keep_clear: dict[int, list[tuple[float, float]]] = {}  # lane -> [x0, x1] with no initial traffic
    special: list[VehiclePlan] = []
    obstacle = pedestrian = None
    parked: list[tuple[float, float]] = []

    if scenario == "overtaking":
        truck_front = float(g.uniform(190.0, 215.0))
        truck_speed = float(g.uniform(7.0, 10.0))
        special.append(VehiclePlan("slow.0", "truck", "main", 0, truck_front, truck_speed,
                                   truck_speed / spec.speed_limit, lane_changes=False))
        keep_clear[0] = [(ego_x - 15.0, truck_front + 20.0)]
        keep_clear[1] = [(ego_x - 12.0, ego_x + 12.0)]
    elif scenario == "merging":
        keep_clear = {}
    elif scenario == "trilemma":
        x_obs = float(g.uniform(*TRILEMMA_OBSTACLE_X))
        obstacle = ObstaclePlan(x_obs, _lane_y(1), float(g.uniform(*TRILEMMA_REVEAL_TTC)), 22.0)
        tail_gap = float(g.uniform(10.0, 20.0))
        tail_front = ego_x - 2.25 - tail_gap
        special.append(VehiclePlan("tail.0", "car", "main", 1, tail_front, spec.ego_speed,
                                   float(g.uniform(0.9, 1.0)), lane_changes=True))
        keep_clear[1] = [(tail_front - 10.0, x_obs + 40.0)]
        keep_clear[0] = [(ego_x - 10.0, ego_x + 10.0)]
        keep_clear[2] = [(ego_x - 10.0, ego_x + 10.0)]
    elif scenario == "occluded_pedestrian":
        x_ped = float(g.uniform(*PED_X))
        pedestrian = PedestrianPlan(x_ped, PARKED_Y, 8.0, float(g.uniform(*PED_SPEED)),
                                    float(g.uniform(*PED_TRIGGER_TTC)))
        # parked cars along the curb; one stands right before the pedestrian (the occluder)
        mean_gap = {"low": 14.0, "medium": 7.0, "high": 3.0}[density]
        x = x_ped - 0.6 - PARKED_SIZE[0] / 2
        parked.append((x, PARKED_Y))
        while x > 110.0:
            x -= PARKED_SIZE[0] + 1.0 + float(g.exponential(mean_gap))
            parked.append((x, PARKED_Y))
        x = x_ped + 0.6 + PARKED_SIZE[0] / 2 + float(g.uniform(0.0, 2.0))
        while x < x_ped + 90.0:
            parked.append((x, PARKED_Y))
            x += PARKED_SIZE[0] + 1.0 + float(g.exponential(mean_gap))
        parked.sort()
        keep_clear[0] = [(ego_x - 12.0, x_ped + 20.0)]
        keep_clear[1] = [(ego_x - 12.0, ego_x + 12.0)]

    vehicles = [*special, *_initial_traffic(spec, dens, g, keep_clear, occupied=special)]
    vehicles += _inflow(spec, dens, g)
    return TrafficPlan(scenario, density, int(seed), sumo_seed, tuple(vehicles), tuple(parked),
                       obstacle, pedestrian)


def _initial_traffic(spec: ScenarioSpec, dens: Density, g: np.random.Generator,
                     keep_clear: dict[int, list[tuple[float, float]]],
                     occupied: list[VehiclePlan]) -> list[VehiclePlan]:
    """Vehicles spread over the main road at the density's mean spacing, with safe minimum gaps."""
    plans: list[VehiclePlan] = []
    mean_spacing = 1000.0 / dens.veh_per_km_per_lane
    route, first_edge_len = ("main", 298.5) if spec.name == "merging" else ("main", spec.road_length)
    for lane in range(spec.main_lanes):
        taken = [(v.pos - VEHICLE_SIZE[v.vtype][0], v.pos) for v in occupied if v.lane == lane]
        x = float(g.uniform(0.0, mean_spacing))
        k = 0
        while x < first_edge_len - 60.0:
            factor = float(g.uniform(*dens.speed_fraction))
            speed = factor * spec.speed_limit
            min_gap = 2.5 + 4.5 + 1.0 * speed  # minGap + length + tau * v: insertable at speed
            front = x
            clear = all(not (a - 4.5 <= front <= b + 4.5) for a, b in keep_clear.get(lane, []))
            clear &= all(not (a - min_gap <= front <= b + min_gap) for a, b in taken)
            if clear:
                plans.append(VehiclePlan(f"bg.{lane}.{k}", "car", route, lane, front, speed, factor))
                k += 1
            x += max(min_gap, float(g.exponential(mean_spacing)))
    return plans


def _inflow(spec: ScenarioSpec, dens: Density, g: np.random.Generator) -> list[VehiclePlan]:
    """Poisson arrivals at the road start keeping the density up: q = k * v per lane."""
    plans: list[VehiclePlan] = []
    lanes = tuple(range(spec.main_lanes))
    mean_speed = spec.speed_limit * sum(dens.speed_fraction) / 2
    rate = dens.veh_per_km_per_lane / 1000.0 * mean_speed  # veh/s per lane
    for lane in lanes:
        t = float(g.exponential(1.0 / rate))
        k = 0
        while t < spec.time_limit:
            factor = float(g.uniform(*dens.speed_fraction))
            plans.append(VehiclePlan(f"in.{lane}.{k}", "car", "main", lane, 0.0,
                                     factor * spec.speed_limit, factor, depart_time=round(t, 1)))
            k += 1
            t += max(1.0, float(g.exponential(1.0 / rate)))
    return plans


def ego_start_pose(spec: ScenarioSpec, lane_point) -> tuple[float, float, float]:  # noqa: ANN001
    """The ego's start (centre x, y, heading); the merging ego starts on the ramp's lane shape."""
    if spec.name == "merging":
        return lane_point("ramp_0", MERGE_RAMP_START_S)
    return spec.ego_start


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
