"""The libsumo session behind one env: start/reload, insert traffic, move the ego, read agents.

libsumo holds one simulation per process, and a second ``libsumo.start`` silently replaces the
running one (SUMO-NOTES), so this module refuses a second live session in a process: vector envs
put each env in its own worker process (``hcrmp_data.sim.vector``). libsumo is imported only here,
inside functions, so a parent process that only coordinates workers never loads it.

How background traffic perceives the ego: SUMO (without the costly sublane model) puts a vehicle in
exactly one lane, so an ego straddling two lanes would be invisible to the second lane's drivers.
We place a *shadow* vehicle of the ego's size in that second lane at the ego's position whenever the
ego's box reaches into it, so drivers in both lanes brake for it; when the ego is inside one lane the
shadow waits on a disconnected depot edge. The shadow costs one ``moveToXY`` per step (measured in
``hcrmp-data bench env``), far less than the sublane model's ~70%. Our own geometry decides
collisions, so even a driver that does not brake in time is never a silent drive-through.
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import os
import sys
from pathlib import Path
from typing import Any

from hcrmp_data.errors import SimulationError
from hcrmp_data.sim import native
from hcrmp_data.sim.networks import NETWORK_DIR
from hcrmp_data.sim.observation import KIND_STATIC, KIND_VEHICLE
from hcrmp_data.sim.scenarios import VEHICLE_SIZE, TrafficPlan, VehiclePlan

STEP_LENGTH = 0.1  # s
EGO = "ego"
SHADOW = "ego.shadow"
PED_PROXY = "ped.proxy"
OBSTACLE = "obstacle"
HELPERS = (SHADOW, PED_PROXY)
DEPOT_POS = {SHADOW: 10.0, PED_PROXY: 30.0, OBSTACLE: 50.0}
DEFAULT_SIZE = (4.5, 1.8)  # m: length, width of a vehicle not inserted by us (none is, in practice)
CONTEXT_RANGE = 85.0  # m around the ego front: covers the 75 m sensor range from the eye plus box lengths

_active_session: SumoSession | None = None


def sumo_options(net_file: Path, routes_file: Path, seed: int) -> list[str]:
    """SUMO's command line, shared by the env and the raw-libsumo benchmark baseline.

    collision action ``warn`` (``teleport`` hides ego collisions), junction collision checks,
    teleporting off (traffic is never silently reshaped), an explicit seed. SUMO's messages go to the
    session's log file (see ``_StderrToLog``), never to the terminal.
    """
    return [
        "sumo",
        "-n", str(net_file),
        "-a", f"{NETWORK_DIR / 'vtypes.add.xml'},{routes_file}",
        "--step-length", str(STEP_LENGTH),
        "--seed", str(int(seed)),
        "--collision.action", "warn",
        "--collision.check-junctions", "true",
        "--collision.mingap-factor", "0",
        "--time-to-teleport", "-1",
        "--max-depart-delay", "5",
        "--no-step-log", "true",
        "--duration-log.disable", "true",
    ]


_LIBSUMO: Any = None


def _libsumo() -> Any:
    """Import libsumo on first use; its import-time banner (a pyarrow version note) goes to the log."""
    global _LIBSUMO
    if _LIBSUMO is None:
        with contextlib.redirect_stdout(io.StringIO()) as banner:
            import libsumo
        _LIBSUMO = libsumo
        _import_banner.append(banner.getvalue())
    return _LIBSUMO


_import_banner: list[str] = []


@functools.cache
def _subscribed() -> tuple[int, int, int]:
    """The variables the ego's context subscription reports per vehicle: position, angle, speed."""
    const = _libsumo().constants
    return const.VAR_POSITION, const.VAR_ANGLE, const.VAR_SPEED


class _StderrToLog:
    """Send the C-level stderr (where SUMO prints warnings and errors) to the log file during a call.

    SUMO has no option that keeps messages off the console, and emergency-braking warnings flood it
    under remote control; two dup2 calls per step are the price (about a microsecond).
    """

    def __init__(self, log_file: Path) -> None:
        log_file.parent.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(log_file, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        self.saved = os.dup(2)
        for text in _import_banner:
            os.write(self.fd, text.encode())
        _import_banner.clear()

    def __enter__(self) -> None:
        sys.stderr.flush()
        os.dup2(self.fd, 2)

    def __exit__(self, *exc: object) -> None:
        os.dup2(self.saved, 2)

    def close(self) -> None:
        os.close(self.fd)
        os.close(self.saved)


class SumoSession:
    """One live libsumo simulation in this process."""

    def __init__(self) -> None:
        global _active_session
        if _active_session is not None:
            raise SimulationError(
                "a SUMO simulation is already running in this process: libsumo allows one per process and a "
                "second start would silently replace it. Close the first env, or use "
                "hcrmp_data.sim.make_vec_env(...) to run several envs in worker processes."
            )
        _active_session = self
        self._started = False
        self._pending: list[VehiclePlan] = []
        self._special_ids: set[str] = set()
        self._sizes: dict[str, tuple[float, float]] = {}
        self._shadow_active = False
        self.log_file: Path | None = None
        self._quiet: _StderrToLog | None = None

    # ---- lifecycle -------------------------------------------------------------------------------
    def start(self, options: list[str], log_file: Path) -> None:
        """Start SUMO (first episode) or reload it with new options (later episodes)."""
        ls = _libsumo()
        if self._quiet is None or self.log_file != log_file:
            if self._quiet is not None:
                self._quiet.close()
            self._quiet = _StderrToLog(log_file)
        self.log_file = log_file
        try:
            with self._quiet:
                if self._started:
                    ls.load(options[1:])
                else:
                    ls.start(options)
                    self._started = True
        except Exception as exc:  # libsumo raises TraCIException / FatalTraCIError / RuntimeError
            raise SimulationError(f"SUMO failed to start: {exc}; see {log_file}{self._log_tail()}") from exc

    def close(self) -> None:
        """Close SUMO and free the process's single simulation slot."""
        global _active_session
        if self._started:
            try:
                _libsumo().close()
            except Exception:  # already closed by a SUMO error
                pass
            self._started = False
        if self._quiet is not None:
            self._quiet.close()
            self._quiet = None
        if _active_session is self:
            _active_session = None

    def _log_tail(self) -> str:
        if self.log_file and self.log_file.exists():
            lines = [ln for ln in self.log_file.read_text(errors="replace").splitlines() if "Error" in ln]
            if lines:
                return f" (last error: {lines[-1].strip()})"
        return ""

    # ---- episode set-up ---------------------------------------------------------------------------
    def populate(self, plan: TrafficPlan, ego_route: str, ego_front: tuple[float, float, float],
                 ego_speed: float) -> None:
        """Insert the ego, the helper vehicles and the plan's traffic; run one step to place them."""
        self._sizes = {EGO: (4.5, 1.8), SHADOW: (4.5, 1.8)}
        self._special_ids = set(HELPERS)
        self._shadow_active = False
        try:
            with self._quiet:
                self._populate(plan, ego_route, ego_front, ego_speed)
        except SimulationError:
            raise
        except Exception as exc:
            raise SimulationError(f"SUMO rejected the episode set-up: {exc}{self._log_tail()}") from exc

    def _populate(self, plan: TrafficPlan, ego_route: str, ego_front: tuple[float, float, float],
                  ego_speed: float) -> None:
        ls = _libsumo()
        v = ls.vehicle
        # the ego departs where it starts, so SUMO never sees it jump through traffic
        v.add(EGO, ego_route, typeID="ego", depart="now", departSpeed=f"{ego_speed:.2f}")
        helpers = [(SHADOW, "shadow"), (PED_PROXY, "pedestrian_proxy")]
        if plan.obstacle is not None:
            helpers.append((OBSTACLE, "obstacle"))
            self._sizes[OBSTACLE] = VEHICLE_SIZE["obstacle"]
            self._special_ids.add(OBSTACLE)
        for helper, vtype in helpers:
            v.add(helper, "depot", typeID=vtype, depart="now", departPos=str(DEPOT_POS[helper]), departSpeed="0")
        self._pending = sorted((p for p in plan.vehicles if p.depart_time > 0), key=lambda p: p.depart_time)
        # front-most first: each vehicle is inserted behind those already placed, so only its leader
        # constrains it and departSpeed="max" always finds a safe speed
        for p in sorted((p for p in plan.vehicles if p.depart_time <= 0), key=lambda p: -p.pos):
            self._add(p)
        v.moveToXY(EGO, "", -1, ego_front[0], ego_front[1], angle=90.0 - math.degrees(ego_front[2]), keepRoute=2)
        ls.simulationStep()
        for helper, _ in helpers:
            v.setSpeedMode(helper, 0)
            v.setLaneChangeMode(helper, 0)
            v.setSpeed(helper, 0.0)
        v.setSpeedMode(EGO, 0)
        v.setLaneChangeMode(EGO, 0)
        self.move_ego(*ego_front, ego_speed)
        v.subscribeContext(EGO, ls.constants.CMD_GET_VEHICLE_VARIABLE, CONTEXT_RANGE, list(_subscribed()))
        ls.simulationStep()

    def _add(self, p: VehiclePlan) -> None:
        v = _libsumo().vehicle
        # departSpeed "max": inserted at the fastest safe speed up to the planned one, never refused
        v.add(p.vid, p.route, typeID=p.vtype, depart="now", departLane=str(p.lane), departPos=f"{p.pos:.2f}",
              departSpeed="max")
        v.setSpeedFactor(p.vid, p.speed_factor)
        if not p.lane_changes:
            v.setLaneChangeMode(p.vid, 0)
        self._sizes[p.vid] = VEHICLE_SIZE[p.vtype]

    def insert_due(self, time_s: float) -> None:
        """Add the inflow vehicles whose departure time has come."""
        while self._pending and self._pending[0].depart_time <= time_s + 1e-9:
            self._add(self._pending.pop(0))

    # ---- per-step control ------------------------------------------------------------------------
    def move_ego(self, x: float, y: float, heading: float, speed: float) -> None:
        """Place the ego (front-bumper point, as SUMO positions vehicles) and tell SUMO its true speed."""
        v = _libsumo().vehicle
        v.moveToXY(EGO, "", -1, x, y, angle=90.0 - math.degrees(heading), keepRoute=2)
        v.setPreviousSpeed(EGO, speed)

    def move_shadow(self, front: tuple[float, float, float] | None, speed: float) -> None:
        """Put the ego's shadow in the second lane the ego reaches into, or back in the depot."""
        v = _libsumo().vehicle
        if front is None:
            if self._shadow_active:
                v.moveToXY(SHADOW, "depot", 0, DEPOT_POS[SHADOW], -1001.6, angle=90.0, keepRoute=2)
                v.setPreviousSpeed(SHADOW, 0.0)
                v.setSpeed(SHADOW, 0.0)
                self._shadow_active = False
            return
        x, y, heading = front
        v.moveToXY(SHADOW, "", -1, x, y, angle=90.0 - math.degrees(heading), keepRoute=2)
        v.setPreviousSpeed(SHADOW, speed)
        v.setSpeed(SHADOW, speed)
        self._shadow_active = True

    def move_pedestrian_proxy(self, xy: tuple[float, float] | None) -> None:
        """Mirror the scripted pedestrian into SUMO while it is on the carriageway, so traffic brakes."""
        v = _libsumo().vehicle
        if xy is None:
            return
        v.moveToXY(PED_PROXY, "", -1, xy[0] + 0.3, xy[1], angle=0.0, keepRoute=2)
        v.setPreviousSpeed(PED_PROXY, 0.0)

    def park_pedestrian_proxy(self) -> None:
        """Return the proxy to the depot once the pedestrian has left the carriageway."""
        v = _libsumo().vehicle
        v.moveToXY(PED_PROXY, "depot", 0, DEPOT_POS[PED_PROXY], -1001.6, angle=90.0, keepRoute=2)

    def reveal_obstacle(self, rear_x: float, y: float) -> None:
        """Move the waiting stopped vehicle into the ego lane with its rear at ``rear_x`` (trilemma)."""
        v = _libsumo().vehicle
        v.moveToXY(OBSTACLE, "", -1, rear_x + 4.5, y, angle=90.0, keepRoute=2)
        v.setPreviousSpeed(OBSTACLE, 0.0)
        v.setSpeed(OBSTACLE, 0.0)
        self._special_ids.discard(OBSTACLE)  # from now on it is an agent like any other

    def step(self) -> None:
        """Advance SUMO by one step; a SUMO error becomes a SimulationError naming the log."""
        try:
            with self._quiet:
                _libsumo().simulationStep()
        except Exception as exc:
            raise SimulationError(f"SUMO failed during a step: {exc}{self._log_tail()}") from exc

    # ---- reading ---------------------------------------------------------------------------------
    def agent_rows(self) -> tuple[list[str], list[tuple[float, ...]]]:
        """Ids and rows (cx, cy, heading, half_length, half_width, vx, vy, kind) of every SUMO vehicle
        within CONTEXT_RANGE of the ego, except the ego and its helpers; kind 2 for the stopped obstacle.

        The C kernel when built (``native``), else ``agent_rows_py``: the same rows, bit for bit.
        """
        ls = _libsumo()
        results = ls.vehicle.getContextSubscriptionResults(EGO)
        kernels = native.c
        if kernels is None:
            return self.agent_rows_py(results)
        return kernels.agent_rows(results, EGO, self._special_ids, self._sizes, DEFAULT_SIZE, *_subscribed(), OBSTACLE,
                                  KIND_STATIC, KIND_VEHICLE)

    def agent_rows_py(self, results: dict[str, dict[int, Any]]) -> tuple[list[str], list[tuple[float, ...]]]:
        """``agent_rows`` in plain Python over the subscription results (the reference of the C kernel):
        one pass, no per-vehicle numpy calls."""
        pos_key, ang_key, spd_key = _subscribed()
        ids: list[str] = []
        rows: list[tuple[float, ...]] = []
        sizes = self._sizes
        special = self._special_ids
        cos, sin, radians = math.cos, math.sin, math.radians
        for vid, values in results.items():
            if vid == EGO or vid in special:
                continue
            length, width = sizes.get(vid, DEFAULT_SIZE)
            fx, fy = values[pos_key]
            heading = radians(90.0 - values[ang_key])
            c, s = cos(heading), sin(heading)
            speed = values[spd_key]
            rows.append((fx - 0.5 * length * c, fy - 0.5 * length * s, heading, 0.5 * length, 0.5 * width,
                         speed * c, speed * s, KIND_STATIC if vid == OBSTACLE else KIND_VEHICLE))
            ids.append(vid)
        return ids, rows

    def vehicle_count(self) -> int:
        """Vehicles SUMO is driving now (including the ego and its helpers)."""
        return int(_libsumo().vehicle.getIDCount())

    def sumo_collisions(self) -> set[str]:
        """SUMO's own collision list involving the ego this step (a cross-check, not the signal)."""
        ids = set()
        for col in _libsumo().simulation.getCollisions():
            if EGO in (col.collider, col.victim):
                ids.add(col.victim if col.collider == EGO else col.collider)
        return ids - set(HELPERS)


def routes_file(scenario: str) -> Path:
    """The routes additional file of a scenario's network."""
    return NETWORK_DIR / scenario / f"{scenario}.routes.xml"
