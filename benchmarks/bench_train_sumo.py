"""End-to-end PPO training throughput on SUMO in the experiments' configuration, next to Stable-Baselines3.

What is timed, per run, each run in its own spawned process (libsumo: one simulation per process;
this parent never imports it), ``--updates`` PPO updates of n_envs x n_steps (4 x 256) env steps:

* ``ours-ppo``: ``rl.train_stage.train_checkpoint`` itself, i.e. what ``hcrmp-data train --method ppo``
  does: DEFAULT_PPO as ``resolve_ppo`` resolves it (today 4 envs in async spawned workers, n_steps 256,
  minibatch 256, 10 epochs, lr 3e-4 annealed, reward and observation normalisation, Beta policy, GRU 64
  over J = 4 frames, tanh trunks [64, 64], 1 critic, one torch thread, steering noise correlated in time
  and annealed), a checkpoint written after every update.
* ``ours-hcrmp``: the same for ``--method hcrmp``: 3 critics, ASR + lambda appended to the state,
  lambda per step from the hints through the Semantic Cache (``scm.preseed = true``, as the shipped
  profiles set), every lookup drained and stored after each update.
* ``sb3``: SB3 PPO, its nearest equivalent: the same 4 envs (``rl.envs.make_learner_env`` with
  ``--method ppo``: the raw state, the env's scalar reward) in a spawned ``SubprocVecEnv``, the same
  n_steps, batch, epochs, annealed lr, gamma, GAE lambda, clip, ``VecNormalize(norm_obs=True,
  norm_reward=True)`` (norm_obs follows DEFAULT_PPO's ``network.normalize_obs``, on since version 7),
  separate tanh MLPs [64, 64] for pi and vf, one torch thread. It differs in what
  SB3 lacks: a Gaussian policy (ours: Beta), an MLP over ``VecFrameStack(4)`` (ours: a GRU over the
  same 4 frames), white exploration noise (ours: the steering's correlated, ``rl.exploration``), 1 critic
  (ours-hcrmp: 3), no checkpoint per update.

Figures per run: ``steps_per_s`` = env steps / seconds of collection + update (start-up excluded;
ours: each update as ``ppo.train`` times it, so the checkpoint write and lookup drain between
updates are left out; SB3: from its first rollout to the end of ``learn``), and
``end_to_end_steps_per_s`` = env steps / seconds from creating the env workers to closing them
(ours: ``train_checkpoint``'s ``wall_s``; ``command_s`` adds writing the artifact). ``start_s``:
seconds before the first update began (ours: store set-up, workers spawned, envs reset; SB3: its
workers, which import torch, its model, its reset); SB3's ``close_s``: closing its workers. Rounds
alternate ours-ppo, sb3, ours-hcrmp; the runs report medians over rounds, the ratios are of those
medians (and per round, for the spread).

The hints for ours-hcrmp are built first, untimed, in a temporary home as tests/cli does: a KB with
the hash embedder (training never embeds text: the SCM looks hints up by condition vector, so the
embedder only changes which passages anchored the weights, not the cost), a scripted rollout of
ROLLOUT_EPISODES episodes on the benchmarked cell, and surrogate hints with 4 samples per condition.

    python benchmarks/bench_train_sumo.py [--updates 8] [--rounds 3] [--scenario overtaking]
        [--density medium] [--out sumo_train.json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path
from queue import Empty
from typing import Any

from hcrmp_data.names import DENSITIES, SCENARIOS  # a fixed density: the hints' rollout needs one

ROLLOUT_EPISODES = 10  # the smoke profile's rollout budget per cell
FIGURES = ("steps_per_s", "end_to_end_steps_per_s")  # env steps/s: collection + update; end to end
SB3_DIFFERENCES = ["policy: Gaussian (SB3) vs Beta (ours)",
                   "memory: MLP over VecFrameStack(4) (SB3) vs GRU over the same 4 frames (ours)",
                   "critics: 1 (SB3, ours-ppo) vs 3 (ours-hcrmp: safety, efficiency, comfort)",
                   "observation: raw state (SB3, ours-ppo) vs raw + ASR + lambda (ours-hcrmp)",
                   "exploration: white (SB3) vs steering noise correlated in time through a copula, annealed to "
                   "white (ours: DEFAULT_PPO's action_noise_rho [0, 0.8], action_noise_anneal 0.75; version 9)",
                   "ours writes a checkpoint after every update (and ours-hcrmp its SCM lookups), SB3 nothing"]


def build_hints(home: str, scenario: str, density: str, queue: Any) -> None:
    """KB (hash embedder), scripted rollout and surrogate hints in ``home``; untimed set-up."""
    from hcrmp_data.hints.config import HintsConfig
    from hcrmp_data.hints.gen import gen_hints
    from hcrmp_data.kb.build import build_kb
    from hcrmp_data.rollout.build import build_rollout
    from hcrmp_data.rollout.config import RolloutConfig

    kb = build_kb(home, embedder="hash").artifact.id
    rollout = build_rollout(home, RolloutConfig(scenario, density, episodes=ROLLOUT_EPISODES, seed=0)).artifact.id
    hints = gen_hints(home, HintsConfig(samples=4, seed=0), conditions=[rollout], kb=kb)
    queue.put({"kb": kb, "rollout": rollout, "hints": hints.artifact.id,
               "hinted_conditions": hints.summary.get("conditions")})


def train_config(method: str, scenario: str, density: str, steps: int) -> Any:
    """The TrainConfig of ``hcrmp-data train --method METHOD`` with the profiles' ``scm.preseed = true``."""
    from hcrmp_data.rl.config import TrainConfig
    from hcrmp_data.rl.methods import get_method

    scm = {"preseed": True} if get_method(method).needs_hints else {}
    return TrainConfig(method=method, scenario=scenario, density=density, steps=steps, seed=0, scm=scm)


def run_ours(home: str, method: str, scenario: str, density: str, steps: int, hints: str | None,
             queue: Any) -> None:
    import hcrmp_data.rl.ppo  # noqa: F401  (torch imported before the clock starts, as on SB3's side)
    from hcrmp_data.rl.train_stage import train_checkpoint

    rows: list[tuple[Any, float]] = []  # (curve row, when it was reported)
    t0 = time.perf_counter()
    result = train_checkpoint(home, train_config(method, scenario, density, steps), hints,
                              progress=lambda row, shares: rows.append((row, time.perf_counter())))
    command_s = time.perf_counter() - t0
    assert result.created, "a fresh home trains from scratch"
    s = result.summary
    seconds = [rows[0][0].env_steps / r.steps_per_s for r, _ in rows]  # each update as ppo.train times it
    out = {"env_steps": s["env_steps"], "episodes_ended": sum(r.episodes for r, _ in rows),
           "steps_per_s": s["env_steps"] / sum(seconds), "end_to_end_steps_per_s": s["env_steps"] / s["wall_s"],
           "wall_s": s["wall_s"], "start_s": rows[0][1] - t0 - seconds[0], "command_s": command_s,
           "per_update_steps_per_s": [r.steps_per_s for r, _ in rows]}
    if "scm" in s:
        out["scm_shares"] = s["scm"]["shares"]
    queue.put(out)


def sb3_config(ppo: Any) -> dict[str, Any]:
    """SB3 PPO's settings, taken from our resolved PPOConfig so both sides share the numbers."""
    return {"n_envs": ppo.n_envs, "vec_env": "SubprocVecEnv(spawn)", "n_steps": ppo.n_steps,
            "batch_size": ppo.minibatch_size, "n_epochs": ppo.n_epochs, "learning_rate": ppo.learning_rate,
            "anneal_lr": ppo.anneal_lr, "gamma": ppo.gamma, "gae_lambda": ppo.gae_lambda,
            "clip_range": ppo.clip_range, "ent_coef": ppo.ent_coef, "vf_coef": ppo.vf_coef,
            "max_grad_norm": ppo.max_grad_norm, "frame_stack": ppo.network.frames,
            "normalize_reward": ppo.normalize_reward, "norm_obs": ppo.network.normalize_obs,
            "net_arch": {"pi": list(ppo.network.hidden_sizes), "vf": list(ppo.network.hidden_sizes)},
            "activation": "tanh", "policy": "MlpPolicy (diagonal Gaussian)", "torch_threads": 1}


def run_sb3(home: str, scenario: str, density: str, steps: int, cfg: dict[str, Any], queue: Any) -> None:
    import functools

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import SubprocVecEnv, VecFrameStack, VecNormalize

    from hcrmp_data.rl.envs import EnvSpec, make_learner_env

    torch.set_num_threads(1)

    class Clock(BaseCallback):  # the first rollout's start, and episodes ended
        def __init__(self) -> None:
            super().__init__()
            self.start, self.ended = 0.0, 0

        def _on_rollout_start(self) -> None:
            self.start = self.start or time.perf_counter()

        def _on_step(self) -> bool:
            self.ended += int(self.locals["dones"].sum())
            return True

    n, lr = cfg["n_envs"], cfg["learning_rate"]
    t0 = time.perf_counter()
    fns = [functools.partial(make_learner_env, EnvSpec("ppo", scenario, density, 0, index=i, n_envs=n, home=home))
           for i in range(n)]
    env = VecNormalize(VecFrameStack(SubprocVecEnv(fns, start_method="spawn"), cfg["frame_stack"]),
                       norm_obs=cfg["norm_obs"],
                       norm_reward=cfg["normalize_reward"], gamma=cfg["gamma"])
    model = PPO("MlpPolicy", env, n_steps=cfg["n_steps"], batch_size=cfg["batch_size"], n_epochs=cfg["n_epochs"],
                learning_rate=(lambda remaining: lr * remaining) if cfg["anneal_lr"] else lr, gamma=cfg["gamma"],
                gae_lambda=cfg["gae_lambda"], clip_range=cfg["clip_range"], ent_coef=cfg["ent_coef"],
                vf_coef=cfg["vf_coef"], max_grad_norm=cfg["max_grad_norm"], seed=0, device="cpu", verbose=0,
                policy_kwargs={"net_arch": cfg["net_arch"], "activation_fn": torch.nn.Tanh})
    clock = Clock()
    model.learn(total_timesteps=steps, callback=clock)
    learned = time.perf_counter()
    env.close()
    wall = time.perf_counter() - t0
    done = int(model.num_timesteps)
    queue.put({"env_steps": done, "episodes_ended": clock.ended, "steps_per_s": done / (learned - clock.start),
               "end_to_end_steps_per_s": done / wall, "wall_s": wall, "start_s": clock.start - t0,
               "close_s": t0 + wall - learned})


def resolved_ppo(method: str, scenario: str, density: str, steps: int) -> Any:
    from hcrmp_data.rl.methods import get_method
    from hcrmp_data.rl.train_stage import resolve_ppo

    return resolve_ppo(train_config(method, scenario, density, steps), get_method(method))


def _with_parent(target: Any, *args: Any) -> None:
    """``target(*args)`` in a process that ends when the benchmark does (``hcrmp_data.workers``)."""
    from hcrmp_data.workers import exit_with_parent

    exit_with_parent()
    target(*args)


def spawn(target: Any, *args: Any) -> dict[str, Any]:
    """``target(*args, queue)`` in a fresh spawned process; its one result (a crash is an error here)."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_with_parent, args=(target, *args, queue))
    proc.start()
    while True:
        try:
            out = queue.get(timeout=5.0)
            break
        except Empty:
            if not proc.is_alive():
                raise RuntimeError(f"{target.__name__} died (exit code {proc.exitcode})") from None
    proc.join()
    return out


def fresh_home(base: Path, root: Path, name: str) -> str:
    """A copy of the home holding the hints: every run trains from scratch (no existing checkpoint id)."""
    target = root / name
    shutil.copytree(base, target)
    return str(target)


def summarise(results: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {k: statistics.median(r[k] for r in results) for k in (*FIGURES, "wall_s", "start_s")}
    return {**out, "env_steps": results[0]["env_steps"], "rounds": results}


def machine() -> dict[str, Any]:
    cpuinfo = Path("/proc/cpuinfo").read_text().splitlines() if Path("/proc/cpuinfo").exists() else []
    cpu = next((line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name")), "")
    git = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True,
                         cwd=Path(__file__).parent)
    return {"nproc": len(os.sched_getaffinity(0)), "cpu": cpu or platform.processor(), "platform": platform.platform(),
            "python": platform.python_version(), "git": git.stdout.strip() or "unknown"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=8, help="PPO updates per run (of n_envs x n_steps env steps)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of ours-ppo, sb3, ours-hcrmp; medians")
    parser.add_argument("--scenario", choices=SCENARIOS, default="overtaking")
    parser.add_argument("--density", choices=DENSITIES, default="medium")
    parser.add_argument("--out", default=None, help="also write the JSON summary here")
    parser.add_argument("--no-sb3", action="store_true", help="time ours only (no ratios), e.g. for bench_train_ab.py")
    args = parser.parse_args()
    load_before = os.getloadavg()
    cell = (args.scenario, args.density)
    ppo = {m: resolved_ppo(m, *cell, 1) for m in ("ppo", "hcrmp")}
    steps = args.updates * ppo["ppo"].batch_size
    sb3 = sb3_config(ppo["ppo"])
    root = Path(tempfile.mkdtemp(prefix="bench-train-sumo-"))
    try:
        base = root / "base"
        t0 = time.perf_counter()
        hints = spawn(build_hints, str(base), *cell)
        hints["build_s"] = time.perf_counter() - t0
        results: dict[str, list[dict[str, Any]]] = {"ours-ppo": [], "sb3": [], "ours-hcrmp": []}
        for r in range(args.rounds):  # alternating, so a load change on a shared machine hits every side
            results["ours-ppo"].append(spawn(run_ours, fresh_home(base, root, f"ppo-{r}"), "ppo", *cell, steps, None))
            if not args.no_sb3:
                results["sb3"].append(spawn(run_sb3, fresh_home(base, root, f"sb3-{r}"), *cell, steps, sb3))
            results["ours-hcrmp"].append(spawn(run_ours, fresh_home(base, root, f"hcrmp-{r}"), "hcrmp", *cell,
                                               steps, hints["hints"]))
    finally:
        shutil.rmtree(root, ignore_errors=True)
    assert "libsumo" not in sys.modules, "libsumo ran in the benchmark's parent"
    runs = {name: summarise(rs) for name, rs in results.items() if rs}
    ratios = {} if args.no_sb3 else {f"{ours}/sb3": {**{key: runs[ours][key] / runs["sb3"][key] for key in FIGURES},
                              "per_round_steps_per_s": [a["steps_per_s"] / b["steps_per_s"]
                                                        for a, b in zip(results[ours], results["sb3"], strict=True)]}
              for ours in ("ours-ppo", "ours-hcrmp")}
    from hcrmp_data.config import to_dict

    summary = {
        "benchmark": __doc__.splitlines()[0], "scenario": args.scenario, "density": args.density,
        "updates": args.updates, "env_steps_per_update": ppo["ppo"].batch_size, "rounds": args.rounds,
        "ratios": ratios, "runs": runs,
        "config": {"ours-ppo": {**to_dict(ppo["ppo"]), "total_steps": steps},
                   "ours-hcrmp": {**to_dict(ppo["hcrmp"]), "total_steps": steps, "scm": {"preseed": True}},
                   "sb3": sb3, "sb3_differs": SB3_DIFFERENCES},
        "hints": {**hints, "kb_embedder": "hash", "rollout_episodes": ROLLOUT_EPISODES, "samples": 4},
        "machine": {**machine(), "load_average_before": load_before, "load_average_after": os.getloadavg()},
        "versions": {p: version(p) for p in ("hcrmp-data", "torch", "gymnasium", "stable-baselines3",
                                             "eclipse-sumo", "numpy")},
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
    }
    text = json.dumps(summary, indent=2)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
