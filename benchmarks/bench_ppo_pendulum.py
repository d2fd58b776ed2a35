"""Our PPO core next to Stable-Baselines3 PPO on Pendulum-v1, RL-Zoo's tuned hyperparameters, 5 seeds.

RL-Zoo (hyperparams/ppo.yml, "# Tuned" Pendulum-v1): n_envs 4, n_timesteps 1e5, n_steps 1024,
gae_lambda 0.95, gamma 0.9, n_epochs 10, ent_coef 0.0, learning_rate 1e-3, clip_range 0.2,
use_sde True, sde_sample_freq 4; everything else SB3's defaults (batch_size 64, vf_coef 0.5,
max_grad_norm 0.5, MlpPolicy = separate tanh MLPs [64, 64] for pi and vf, orthogonal init).
The zoo entry uses gSDE; our Beta policy replaces it (there is no Gaussian to make state-dependent),
so "ours" differs from the SB3 run in the action distribution only. ``--sb3-gaussian`` adds SB3
without gSDE (a plain diagonal Gaussian) for context.

Both sides get the same network sizes, one torch thread, CPU, and are scored the same way:
the mean of the last rollout's episodes (training, stochastic) and a deterministic evaluation
(Beta mean / Gaussian mean) on the same fixed episode seeds, disjoint from training seeds.
Runs are sequential. Prints one JSON summary on stdout.

    python benchmarks/bench_ppo_pendulum.py [--seeds 0 1 2 3 4] [--out results.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from importlib.metadata import version
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from hcrmp_data.rl.networks import NetworkConfig
from hcrmp_data.rl.policy import evaluate
from hcrmp_data.rl.ppo import PPOConfig, train

ENV_ID = "Pendulum-v1"
FLOOR = -250.0
EVAL_SEEDS = list(range(1_000_000, 1_000_020))  # 20 episodes, disjoint from training seeds
ZOO = {  # RL-Zoo hyperparams/ppo.yml, Pendulum-v1
    "n_envs": 4,
    "n_timesteps": 100_000,
    "n_steps": 1024,
    "gae_lambda": 0.95,
    "gamma": 0.9,
    "n_epochs": 10,
    "ent_coef": 0.0,
    "learning_rate": 1e-3,
    "clip_range": 0.2,
    "use_sde": True,
    "sde_sample_freq": 4,
}
SB3_DEFAULTS = {"batch_size": 64, "vf_coef": 0.5, "max_grad_norm": 0.5, "net_arch": [64, 64]}


def make_env() -> gym.Env:
    return gym.make(ENV_ID)


def run_ours(seed: int, steps: int) -> dict[str, Any]:
    config = PPOConfig(
        seed=seed,
        total_steps=steps,
        n_envs=ZOO["n_envs"],
        n_steps=ZOO["n_steps"],
        gamma=ZOO["gamma"],
        gae_lambda=ZOO["gae_lambda"],
        learning_rate=ZOO["learning_rate"],
        n_epochs=ZOO["n_epochs"],
        minibatch_size=SB3_DEFAULTS["batch_size"],
        clip_range=ZOO["clip_range"],
        ent_coef=ZOO["ent_coef"],
        vf_coef=SB3_DEFAULTS["vf_coef"],
        max_grad_norm=SB3_DEFAULTS["max_grad_norm"],
        network=NetworkConfig(frames=1, hidden_sizes=(64, 64), gru_size=0, activation="tanh"),
    )
    start = time.perf_counter()
    result = train(config, [make_env] * config.n_envs)
    elapsed = time.perf_counter() - start
    returns = evaluate(result.model, make_env, EVAL_SEEDS)
    return {
        "seed": seed,
        "eval_return": float(np.mean(returns)),
        "final_train_return": result.curve[-1].mean_return,
        "env_steps": result.env_steps,
        "steps_per_s": result.env_steps / elapsed,
        "wall_s": elapsed,
    }


def run_sb3(seed: int, steps: int, use_sde: bool) -> dict[str, Any]:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(ENV_ID, n_envs=ZOO["n_envs"], seed=seed)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=ZOO["n_steps"],
        batch_size=SB3_DEFAULTS["batch_size"],
        gae_lambda=ZOO["gae_lambda"],
        gamma=ZOO["gamma"],
        n_epochs=ZOO["n_epochs"],
        ent_coef=ZOO["ent_coef"],
        learning_rate=ZOO["learning_rate"],
        clip_range=ZOO["clip_range"],
        vf_coef=SB3_DEFAULTS["vf_coef"],
        max_grad_norm=SB3_DEFAULTS["max_grad_norm"],
        use_sde=use_sde,
        sde_sample_freq=ZOO["sde_sample_freq"] if use_sde else -1,
        policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]}},
        seed=seed,
        device="cpu",
    )
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    elapsed = time.perf_counter() - start
    ep_info = [e["r"] for e in list(model.ep_info_buffer)[-20:]]  # last 20 episodes = the last rollout
    eval_env = make_env()
    returns = []
    for episode_seed in EVAL_SEEDS:
        obs, _ = eval_env.reset(seed=episode_seed)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = eval_env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return {
        "seed": seed,
        "eval_return": float(np.mean(returns)),
        "final_train_return": float(np.mean(ep_info)) if ep_info else float("nan"),
        "env_steps": int(model.num_timesteps),
        "steps_per_s": model.num_timesteps / elapsed,
        "wall_s": elapsed,
    }


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "eval_return_per_seed": [round(r["eval_return"], 2) for r in runs],
        "final_train_return_per_seed": [round(r["final_train_return"], 2) for r in runs],
        "steps_per_s_per_seed": [round(r["steps_per_s"], 1) for r in runs],
        "mean_eval_return": round(float(np.mean([r["eval_return"] for r in runs])), 2),
        "mean_final_train_return": round(float(np.mean([r["final_train_return"] for r in runs])), 2),
        "mean_steps_per_s": round(float(np.mean([r["steps_per_s"] for r in runs])), 1),
        "env_steps": runs[0]["env_steps"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=ZOO["n_timesteps"])
    parser.add_argument("--sb3-gaussian", action="store_true", help="also run SB3 without gSDE")
    parser.add_argument("--skip-sb3", action="store_true", help="only our PPO (no stable-baselines3 needed)")
    parser.add_argument("--out", help="also write the JSON summary to this file")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    variants: dict[str, list[dict[str, Any]]] = {"ours_beta": []}
    if not args.skip_sb3:
        variants["sb3_gsde"] = []
        if args.sb3_gaussian:
            variants["sb3_gaussian"] = []
    for seed in args.seeds:  # sequential: the benchmark machine has few cores
        for name, runs in variants.items():
            if name == "ours_beta":
                run = run_ours(seed, args.steps)
            else:
                run = run_sb3(seed, args.steps, use_sde=name == "sb3_gsde")
                torch.set_num_threads(1)
            runs.append(run)
            print(
                f"{name} seed {seed}: eval {run['eval_return']:.1f}, "
                f"train {run['final_train_return']:.1f}, {run['steps_per_s']:.0f} steps/s",
                file=sys.stderr,
                flush=True,
            )

    summary: dict[str, Any] = {
        "env": ENV_ID,
        "command": " ".join(["python benchmarks/bench_ppo_pendulum.py", *(argv or sys.argv[1:])]),
        "hyperparameters": {"rl_zoo": ZOO, "sb3_defaults": SB3_DEFAULTS},
        "eval_episodes_per_seed": len(EVAL_SEEDS),
        "floor": FLOOR,
        "results": {name: summarise(runs) for name, runs in variants.items()},
        "versions": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "gymnasium": version("gymnasium"),
            **({"stable_baselines3": version("stable-baselines3")} if not args.skip_sb3 else {}),
        },
        "torch_threads": torch.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
    }
    ours = summary["results"]["ours_beta"]
    summary["ours_passes_floor"] = min(ours["mean_eval_return"], ours["mean_final_train_return"]) >= FLOOR
    if "sb3_gsde" in summary["results"]:
        summary["steps_per_s_ratio_ours_vs_sb3_gsde"] = round(
            ours["mean_steps_per_s"] / summary["results"]["sb3_gsde"]["mean_steps_per_s"], 2
        )
    text = json.dumps(summary, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    return 0 if summary["ours_passes_floor"] else 1


if __name__ == "__main__":
    sys.exit(main())
