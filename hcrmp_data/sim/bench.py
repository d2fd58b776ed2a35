"""``hcrmp-data bench env``: env steps/s against raw libsumo on the same network and traffic.

Both sides run the same episodes (same traffic plans, same SUMO options, same episode lengths,
resets included). Each round is one fresh spawned process, one at a time, so it has one core to
itself; inside it, the env episode and the raw episode of each seed run back to back, so that a shared
machine's drift, which moves over seconds, falls on both sides of a pair alike. Each side first runs
one untimed warm-up episode (imports, libsumo's first start, first-call costs). Times are the process's
CPU time (SUMO runs single-threaded), so other load does not count against either side; on an idle
core CPU time and wall time agree.
The env replays the actions the scripted driver chose in an untimed first pass of the same episode, so
the driver's own time is excluded; the raw baseline moves the ego along the poses that pass recorded,
with the same ``moveToXY`` + ``setPreviousSpeed`` calls, so SUMO's traffic meets the same ego, and does
nothing else (no observation, reward or lane shadow).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from hcrmp_data.names import SCENARIOS
from hcrmp_data.seeding import derive_seed
from hcrmp_data.workers import spawn_pool

WARM_UP_SEED = 999_999_937


def _in_fresh_process(fn, *args):  # noqa: ANN001, ANN202
    with spawn_pool(1) as pool:
        return pool.submit(fn, *args).result()


def env_episode(env, driver, seed: int) -> dict:  # noqa: ANN001
    """One episode of ``env`` (reset included) timed as a whole, like the raw side.

    The scripted ``driver`` first drives it untimed, recording its actions and the ego poses the env
    hands SUMO; then the same seed is replayed with those actions (the env is deterministic, so it is the
    same episode), so neither the driver nor per-step timer calls are counted. Returns steps, CPU
    seconds, the ``trajectory`` (``start``: the front pose and speed the ego is inserted with; ``poses``:
    those of each step, None where the ego was off the road and the env did not move it) and vehicles
    seen. Closes SUMO afterwards (the env starts it again at its next reset), so that the raw twin can
    have this process's one libsumo simulation.
    """
    actions, poses, vehicles, done = [], [], [], False
    unwrapped = env.unwrapped
    obs, _ = env.reset(seed=seed)
    start = (*unwrapped._front(unwrapped.ego), unwrapped.ego.speed)
    driver.reset()
    while not done:
        actions.append(driver(obs))
        obs, _, terminated, truncated, _ = env.step(actions[-1])
        done = terminated or truncated
        ego = unwrapped.ego
        _, on_road = unwrapped._geometry.locate(ego.x, ego.y)  # the env moves the ego only when on the road
        poses.append((*unwrapped._front(ego), ego.speed) if on_road else None)
        if len(actions) % 50 == 0:
            vehicles.append(unwrapped._session.vehicle_count() - 3)  # minus ego and helpers
    try:
        t0 = time.process_time()
        env.reset(seed=seed)
        for action in actions:
            env.step(action)
        spent = time.process_time() - t0
    finally:
        env.close()
    return {"steps": len(actions), "seconds": spent, "trajectory": {"start": start, "poses": poses},
            "vehicles": vehicles}


def raw_episodes(scenario: str, density: str, seeds: list[int], trajectories: list[dict], log_dir: str) -> dict:
    """Raw libsumo: same plans and options, the ego moved along the env episode's own trajectory by the
    same ``moveToXY`` + ``setPreviousSpeed`` calls (so SUMO's traffic meets the same ego), and nothing
    else: no observation, no reward, no lane shadow.

    Times every episode of ``seeds`` (``trajectories[k]`` as ``env_episode`` records it: the ego's
    inserted pose, then one front pose and speed per step, None for a step without a move); ``seconds``
    is their sum."""
    from hcrmp_data.sim.networks import net_path
    from hcrmp_data.sim.scenarios import SPECS, make_plan
    from hcrmp_data.sim.sumo import STEP_LENGTH, SumoSession, routes_file, sumo_options

    spec = SPECS[scenario]
    net = net_path(scenario)
    session = SumoSession()
    log = Path(log_dir) / f"sumo-bench-raw-{scenario}.log"
    per_episode = []
    try:
        for seed, trajectory in zip(seeds, trajectories, strict=True):
            t0 = time.process_time()
            plan = make_plan(scenario, density, seed)  # the same traffic: drawing it is part of a reset
            *front, speed = trajectory["start"]
            session.start(sumo_options(net, routes_file(scenario), plan.sumo_seed), log)
            session.populate(plan, spec.ego_route, tuple(front), speed)
            t = 0.0
            for pose in trajectory["poses"]:
                t += STEP_LENGTH
                if pose is not None:
                    session.move_ego(*pose)
                session.insert_due(t)
                session.step()
            per_episode.append(time.process_time() - t0)
    finally:
        session.close()
    return {"steps": sum(len(tr["poses"]) for tr in trajectories), "seconds": sum(per_episode),
            "per_episode": per_episode}


def round_worker(scenario: str, density: str, seeds: list[int], log_dir: str) -> dict:
    """One round in one process: warm-ups, then per seed the env episode and its raw twin back to back."""
    from hcrmp_data.seeding import pin_threads
    from hcrmp_data.sim import native
    from hcrmp_data.sim.registration import make_env
    from hcrmp_data.sim.scripted import ScriptedDriver

    pin_threads(1)
    env = make_env(scenario, density, log_dir=log_dir)  # one env: the checker wrappers' first calls fall in the warm-up
    driver = ScriptedDriver()
    warm = env_episode(env, driver, WARM_UP_SEED)
    raw_episodes(scenario, density, [WARM_UP_SEED], [warm["trajectory"]], log_dir)
    env_s = raw_s = 0.0
    lengths, vehicles = [], []
    for seed in seeds:
        ep = env_episode(env, driver, seed)
        raw = raw_episodes(scenario, density, [seed], [ep["trajectory"]], log_dir)
        env_s += ep["seconds"]
        raw_s += raw["seconds"]
        lengths.append(ep["steps"])
        vehicles += ep["vehicles"]
    return {"steps": sum(lengths), "env_seconds": env_s, "raw_seconds": raw_s, "lengths": lengths,
            "vehicles": sum(vehicles) / max(len(vehicles), 1), "kernels": native.kernels()}


def bench_env(density: str = "medium", episodes: int = 3, seed: int = 0, log_dir: Path | None = None,
              scenarios: tuple[str, ...] = SCENARIOS, rounds: int = 3) -> dict:
    """The benchmark's JSON document: medians over ``rounds`` rounds (fresh processes) per scenario.

    Shared machines drift; pairing each env episode with its raw twin in the same process, and quoting
    the median of the rounds' ratios, keeps a burst of load on one side from deciding the ratio.
    """
    log = str(log_dir or Path("."))
    seeds = [derive_seed(seed, "bench", i) for i in range(episodes)]
    out: dict = {"density": density, "episodes": episodes, "rounds": rounds, "scenarios": {}}
    for scenario in scenarios:
        env_rates, raw_rates, ratios = [], [], []
        result: dict = {}
        for _ in range(rounds):
            result = _in_fresh_process(round_worker, scenario, density, seeds, log)
            env_rates.append(result["steps"] / result["env_seconds"])
            raw_rates.append(result["steps"] / result["raw_seconds"])
            ratios.append(env_rates[-1] / raw_rates[-1])
        out["kernels"] = result["kernels"]
        out["scenarios"][scenario] = {
            "env_steps_per_s": round(statistics.median(env_rates), 1),
            "raw_steps_per_s": round(statistics.median(raw_rates), 1),
            "ratio": round(statistics.median(ratios), 3),
            "ratio_min": round(min(ratios), 3),
            "vehicles": round(result["vehicles"], 1),
            "steps": result["steps"],
        }
    return out
