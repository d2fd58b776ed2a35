"""``hcrmp-data bench env``: env steps/s against raw libsumo on the same network and traffic.

Both sides run the same episodes (same traffic plans, same SUMO options, same episode lengths,
resets included) in fresh spawned processes, one at a time, so each has one core to itself. Each
worker first runs one untimed warm-up episode (imports, libsumo's first start, first-call costs).
Times are the process's CPU time (SUMO runs single-threaded), so other load on a shared machine
does not count against either side; on an idle core CPU time and wall time agree.
The env is driven by the scripted driver, whose own time is excluded; the raw baseline moves the
ego at constant speed with the same ``moveToXY`` + ``setPreviousSpeed`` calls and does nothing else.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from hcrmp_data.seeding import derive_seed
from hcrmp_data.sim.scenarios import SCENARIOS


def _in_fresh_process(fn, *args):  # noqa: ANN001, ANN202
    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as pool:
        return pool.submit(fn, *args).result()


def env_worker(scenario: str, density: str, seeds: list[int], log_dir: str) -> dict:
    """Time env.reset/env.step over the episodes; returns steps, seconds and episode lengths."""
    from hcrmp_data.seeding import pin_threads
    from hcrmp_data.sim.registration import make_env
    from hcrmp_data.sim.scripted import ScriptedDriver

    pin_threads(1)
    env = make_env(scenario, density, log_dir=log_dir)
    driver = ScriptedDriver()
    lengths, vehicles, spent = [], [], 0.0
    try:
        _warm_up_env(env, driver)
        for seed in seeds:
            t0 = time.process_time()
            obs, _ = env.reset(seed=seed)
            spent += time.process_time() - t0
            driver.reset()
            n, done = 0, False
            while not done:
                action = driver(obs)
                t0 = time.process_time()
                obs, _, terminated, truncated, _ = env.step(action)
                spent += time.process_time() - t0
                n += 1
                done = terminated or truncated
                if n % 50 == 0:
                    vehicles.append(env.unwrapped._session.vehicle_count() - 3)  # minus ego and helpers
            lengths.append(n)
    finally:
        env.close()
    return {"steps": sum(lengths), "seconds": spent, "lengths": lengths,
            "vehicles": sum(vehicles) / max(len(vehicles), 1)}


def _warm_up_env(env, driver) -> None:  # noqa: ANN001
    obs, _ = env.reset(seed=WARM_UP_SEED)
    driver.reset()
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(driver(obs))
        done = terminated or truncated


WARM_UP_SEED = 999_999_937


def raw_worker(scenario: str, density: str, seeds: list[int], lengths: list[int], log_dir: str) -> dict:
    """Raw libsumo: same plans and options, the ego moved at constant speed, no observation or reward."""
    from hcrmp_data.sim.geometry import road_geometry
    from hcrmp_data.sim.networks import net_path
    from hcrmp_data.sim.scenarios import SPECS, ego_start_pose, make_plan
    from hcrmp_data.sim.sumo import STEP_LENGTH, SumoSession, routes_file, sumo_options

    spec = SPECS[scenario]
    net = net_path(scenario)
    geometry = road_geometry(str(net))
    session = SumoSession()
    log = Path(log_dir) / f"sumo-bench-raw-{scenario}.log"
    spent = 0.0
    try:
        for k, (seed, n) in enumerate(zip([WARM_UP_SEED, *seeds], [lengths[0], *lengths], strict=True)):
            t0 = time.process_time()
            plan = make_plan(scenario, density, seed)  # the same traffic: drawing it is part of a reset
            x, y, heading = ego_start_pose(spec, geometry.lane_point)
            c, s = math.cos(heading), math.sin(heading)
            v = spec.ego_speed
            session.start(sumo_options(net, routes_file(scenario), plan.sumo_seed), log)
            session.populate(plan, spec.ego_route, (x + 2.25 * c, y + 2.25 * s, heading), v)
            t = 0.0
            for _ in range(n):
                x += v * c * STEP_LENGTH
                y += v * s * STEP_LENGTH
                t += STEP_LENGTH
                session.move_ego(x + 2.25 * c, y + 2.25 * s, heading, v)
                session.insert_due(t)
                session.step()
            if k > 0:  # episode 0 is the untimed warm-up
                spent += time.process_time() - t0
    finally:
        session.close()
    return {"steps": sum(lengths), "seconds": spent}


def bench_env(density: str = "medium", episodes: int = 3, seed: int = 0, log_dir: Path | None = None,
              scenarios: tuple[str, ...] = SCENARIOS, rounds: int = 3) -> dict:
    """The benchmark's JSON document: medians over ``rounds`` alternating env/raw pairs per scenario.

    Shared machines drift; alternating A B A B and quoting the median of the pairwise ratios keeps a
    burst of load on one side from deciding the ratio.
    """
    log = str(log_dir or Path("."))
    seeds = [derive_seed(seed, "bench", i) for i in range(episodes)]
    out: dict = {"density": density, "episodes": episodes, "rounds": rounds, "scenarios": {}}
    for scenario in scenarios:
        env_rates, raw_rates, ratios = [], [], []
        env: dict = {}
        for _ in range(rounds):
            env = _in_fresh_process(env_worker, scenario, density, seeds, log)
            raw = _in_fresh_process(raw_worker, scenario, density, seeds, env["lengths"], log)
            env_rates.append(env["steps"] / env["seconds"])
            raw_rates.append(raw["steps"] / raw["seconds"])
            ratios.append(env_rates[-1] / raw_rates[-1])
        out["scenarios"][scenario] = {
            "env_steps_per_s": round(statistics.median(env_rates), 1),
            "raw_steps_per_s": round(statistics.median(raw_rates), 1),
            "ratio": round(statistics.median(ratios), 3),
            "ratio_min": round(min(ratios), 3),
            "vehicles": round(env["vehicles"], 1),
            "steps": env["steps"],
        }
    return out
