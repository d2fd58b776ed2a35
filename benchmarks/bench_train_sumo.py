"""End-to-end PPO training throughput on a SUMO scenario, next to Stable-Baselines3 PPO on the same env.

Env: ``overtaking`` at ``medium`` density through the learner's env (``rl.envs.HintEnv`` for
``--method ppo``: the raw 104-entry state, the env's scalar reward). Network: SB3's ``MlpPolicy``
shape on both sides (separate tanh MLPs [64, 64] for actor and critic, J = 1 frame, no GRU).
Hyperparameters: SB3's PPO defaults (n_steps 2048 per env, batch 64, 10 epochs, lr 3e-4), one
torch thread. Throughput = env steps / wall seconds of collection + updates (ours: the sum of the
per-update times; SB3: ``model.learn``), so process start-up is left out of both; the end-to-end
wall time including our worker start-up is reported too. Also reported: process CPU microseconds per
env step over updates 2..n (``cpu_us_per_step``; with one env the process holds env and learner on
both sides) and ``cpu_ratio_sb3_vs_ours_1env`` of the round medians, less noisy than wall time on a
shared machine.

Runs, in one invocation (sequential, each in its own spawned process so libsumo never runs in this
one and every run starts cold):

* ``ours-1env``: 1 env; as ``hcrmp-data train --envs 1`` does, the learner runs in the env's spawned
  process (no per-step IPC)
* ``sb3-1env``: SB3 PPO with its in-process DummyVecEnv (its fastest one-env setup), same env
* ``sb3-1env-subproc``: SB3 with the env in a SubprocVecEnv worker (SB3's process layout of ours-Nenv)
* ``ours-Nenv``: N envs in parallel worker processes (``--parallel N``, n_steps 2048 / N per env)

Floors (issue 6): ours-1env >= 1.0 x sb3-1env; ours with parallel workers >= 300 env steps/s on 2 cores.

    python benchmarks/bench_train_sumo.py [--updates 3] [--parallel 2] [--out sumo_train.json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import sys
import tempfile
import time
from importlib.metadata import version
from typing import Any

SCENARIO, DENSITY = "overtaking", "medium"
N_STEPS = 2048  # SB3's default rollout length (per update, all envs together here)


def _env(index: int, n_envs: int, log_dir: str) -> Any:
    os.environ.setdefault("HCRMP_HOME", log_dir)
    from hcrmp_data.rl.envs import EnvSpec, make_learner_env

    return make_learner_env(EnvSpec("ppo", SCENARIO, DENSITY, 0, index=index, n_envs=n_envs))


def run_ours(n_envs: int, updates: int, workers: int, log_dir: str, queue: Any) -> None:
    os.environ["HCRMP_HOME"] = log_dir
    from hcrmp_data.rl.envs import EnvSpec, env_fns, make_worker_envs
    from hcrmp_data.rl.networks import NetworkConfig
    from hcrmp_data.rl.ppo import PPOConfig, train

    n_steps = N_STEPS // n_envs
    config = PPOConfig(seed=0, total_steps=updates * N_STEPS, n_envs=n_envs, n_steps=n_steps, minibatch_size=64,
                       n_epochs=10, gamma=0.99, gae_lambda=0.95, learning_rate=3e-4, vector_env="async",
                       network=NetworkConfig(frames=1, gru_size=0, hidden_sizes=(64, 64)))
    specs = [EnvSpec("ppo", SCENARIO, DENSITY, 0, index=i, n_envs=n_envs) for i in range(n_envs)]
    cpu: list[float] = []  # process CPU time at the end of each update
    t0 = time.perf_counter()
    # one env: the learner runs in the env's (spawned) process, as ``hcrmp-data train --envs 1`` does
    result = train(config, env_fns(specs), make_envs=lambda fns: make_worker_envs(fns, workers, in_process=n_envs == 1),
                   on_update=lambda row: cpu.append(time.process_time()))
    wall = time.perf_counter() - t0
    per_update = [r.steps_per_s for r in result.curve]
    busy = sum(config.batch_size / s for s in per_update)
    queue.put({"env_steps": result.env_steps, "steps_per_s": result.env_steps / busy, "wall_s": wall,
               "episodes_ended": sum(r.episodes for r in result.curve),
               "end_to_end_steps_per_s": result.env_steps / wall, "n_envs": n_envs, "workers": workers,
               "per_update_steps_per_s": per_update,
               **(_cpu_per_step(cpu) if n_envs == 1 else {})})  # with workers the envs' CPU is elsewhere


def run_sb3(updates: int, subproc: bool, log_dir: str, queue: Any) -> None:
    os.environ["HCRMP_HOME"] = log_dir
    import functools

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import SubprocVecEnv

    torch.set_num_threads(1)
    if subproc:
        env = SubprocVecEnv([functools.partial(_env, 0, 1, log_dir)], start_method="spawn")
    else:
        env = _env(0, 1, log_dir)
    from stable_baselines3.common.callbacks import BaseCallback

    class RolloutStarts(BaseCallback):  # process CPU time at the start of each rollout (= end of the last update)
        def __init__(self) -> None:
            super().__init__()
            self.cpu: list[float] = []

        def _on_rollout_start(self) -> None:
            self.cpu.append(time.process_time())

        def _on_step(self) -> bool:
            return True

    starts = RolloutStarts()
    model = PPO("MlpPolicy", env, n_steps=N_STEPS, batch_size=64, n_epochs=10, learning_rate=3e-4, gamma=0.99,
                gae_lambda=0.95, seed=0, device="cpu", verbose=0, policy_kwargs={"net_arch": [64, 64]})
    t0 = time.perf_counter()
    model.learn(total_timesteps=updates * N_STEPS, callback=starts)
    wall = time.perf_counter() - t0
    cpu = [*starts.cpu[1:], time.process_time()]  # the ends of updates 1..n
    steps = int(model.num_timesteps)
    episodes = env.get_attr("_local_episode")[0] if subproc else env._local_episode
    env.close()
    queue.put({"env_steps": steps, "steps_per_s": steps / wall, "wall_s": wall, "n_envs": 1,
               "episodes_started": int(episodes) + 1, **_cpu_per_step(cpu)})


def _cpu_per_step(cpu_at_update_ends: list[float]) -> dict[str, Any]:
    """Process CPU microseconds per env step over updates 2..n (collection + update; start-up left out).

    This process's CPU only: with one env it holds the env, the learner and SB3 alike, so it is the
    same work measured on both sides, and less sensitive than wall time to other jobs on the machine.
    """
    if len(cpu_at_update_ends) < 2:
        return {}
    steps = (len(cpu_at_update_ends) - 1) * N_STEPS
    return {"cpu_us_per_step": 1e6 * (cpu_at_update_ends[-1] - cpu_at_update_ends[0]) / steps}


def spawn(target: Any, *args: Any) -> dict[str, Any]:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=target, args=(*args, queue))
    proc.start()
    out = queue.get()
    proc.join()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=3, help="PPO updates of 2048 env steps per run")
    parser.add_argument("--parallel", type=int, nargs="+", default=[2, 4], help="env counts of the parallel runs")
    parser.add_argument("--workers", type=int, default=2, help="worker processes simulating at once (parallel runs)")
    parser.add_argument("--rounds", type=int, default=1,
                        help="alternate the one-env runs this many times (ours, sb3, ours, sb3...); medians")
    parser.add_argument("--out", default=None, help="also write the JSON summary here")
    args = parser.parse_args()
    log_dir = tempfile.mkdtemp(prefix="bench-train-sumo-")
    runs: dict[str, Any] = {}
    rounds: dict[str, list[dict[str, Any]]] = {"ours-1env": [], "sb3-1env": []}
    for _ in range(args.rounds):  # alternating, so a load change on a shared machine hits both sides
        rounds["ours-1env"].append(spawn(run_ours, 1, args.updates, 1, log_dir))
        rounds["sb3-1env"].append(spawn(run_sb3, args.updates, False, log_dir))
    for name, results in rounds.items():
        order = sorted(results, key=lambda r: r["steps_per_s"])
        runs[name] = {**order[len(order) // 2], "rounds_steps_per_s": [r["steps_per_s"] for r in results],
                      "rounds_cpu_us_per_step": [r.get("cpu_us_per_step") for r in results]}
    runs["sb3-1env-subproc"] = spawn(run_sb3, args.updates, True, log_dir)
    for n in args.parallel:
        runs[f"ours-{n}env-{min(args.workers, n)}workers"] = spawn(run_ours, n, args.updates, min(args.workers, n),
                                                                   log_dir)
    ratio = runs["ours-1env"]["steps_per_s"] / runs["sb3-1env"]["steps_per_s"]
    cpu = {name: sorted(r["cpu_us_per_step"] for r in rounds[name] if "cpu_us_per_step" in r) for name in rounds}
    cpu_ratio = (cpu["sb3-1env"][len(cpu["sb3-1env"]) // 2] / cpu["ours-1env"][len(cpu["ours-1env"]) // 2]
                 if cpu["ours-1env"] and cpu["sb3-1env"] else None)  # > 1: ours spends less CPU per step
    best_parallel = max(v["steps_per_s"] for k, v in runs.items() if k.startswith("ours-") and v["n_envs"] > 1)
    summary = {
        "scenario": SCENARIO, "density": DENSITY, "updates": args.updates, "n_steps_per_update": N_STEPS,
        "runs": runs,
        "ratio_ours_vs_sb3_1env": ratio,
        "cpu_ratio_sb3_vs_ours_1env": cpu_ratio,
        "floors": {"ours_1env_vs_sb3 >= 1.0": ratio >= 1.0, "parallel >= 300 steps/s": best_parallel >= 300.0},
        "cpu_count": os.cpu_count(), "python": platform.python_version(),
        "load_average_after": os.getloadavg(),
        "versions": {p: version(p) for p in ("torch", "gymnasium", "stable-baselines3", "eclipse-sumo", "numpy")},
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
    }
    text = json.dumps(summary, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
