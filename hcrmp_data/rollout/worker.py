"""What one rollout worker process does: run its share of episodes and return Arrow tables.

Runs in a process started with ``spawn`` (libsumo: one simulation per process, never in the parent).
Everything random comes from the episode seed and ``derive_seed(run seed, purpose, episode)``, so an
episode's rows do not depend on which worker ran it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hcrmp_data.seeding import derive_seed

_KIND_NAMES = ("vehicle", "pedestrian", "static")


@dataclass(frozen=True)
class RolloutJob:
    """One worker's work: these episodes of one (scenario, density) under one policy."""

    scenario: str
    density: str
    episodes: tuple[int, ...]  # episode indices
    seeds: tuple[int, ...]  # their seeds
    run_seed: int
    policy: str  # "scripted", "random" or "checkpoint"
    checkpoint_path: str | None
    hint_period: int  # control steps between conditions
    log_dir: str
    template_version: str
    hint_spec: Any = None  # rl.envs.EnvSpec of a hint-method checkpoint (its hints through the Semantic Cache)


class _CheckpointPolicy:
    """A trained ActorCritic acting by its Beta mean over a window of the last J observations."""

    def __init__(self, path: str, obs_dim: int) -> None:
        import torch

        from hcrmp_data.errors import ConfigError
        from hcrmp_data.rl.policy import MeanPolicy, load_policy

        torch.set_num_threads(1)
        self.model = load_policy(path)
        if self.model.obs_dim != obs_dim:
            raise ConfigError(
                f"--policy {path}: the checkpoint was trained on {self.model.obs_dim}-entry observations, the "
                f"env gives {obs_dim}: retrain it with this hcrmp-data (hcrmp-data train)"
            )
        self.act = MeanPolicy(self.model)

    def reset(self) -> None:
        self.act.reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.act(obs)


def pin_env_threads(n: int = 1) -> None:
    """Pin OpenMP/BLAS threads through the environment only (``seeding.pin_threads`` would import torch,
    2 s per worker; a checkpoint policy pins torch itself)."""
    import os

    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(n)


def frame_agents(env: Any) -> dict[str, Any]:
    """Ids, kinds, boxes, speeds and visibility of every agent the env read for its last observation."""
    return env.unwrapped.agent_snapshot()


def run_job(job: RolloutJob) -> dict[str, Any]:
    """Run the job's episodes; returns ``{"episodes", "steps", "agents", "conditions"}`` Arrow tables."""
    import pyarrow as pa

    from hcrmp_data.hints.conditions import condition_from_obs
    from hcrmp_data.sim.registration import make_env
    from hcrmp_data.sim.scripted import ScriptedDriver

    pin_env_threads(1)
    env = make_env(job.scenario, job.density, log_dir=job.log_dir)
    max_agents = env.unwrapped.max_agents
    raw_dim = int(env.observation_space.shape[0])  # what the steps table and the conditions get
    if job.hint_spec is not None:  # the policy reads hints: the observation gains its ASR and lambda entries
        from hcrmp_data.rl.envs import HintEnv

        env = HintEnv(env, job.hint_spec)
    obs_dim = int(env.observation_space.shape[0])
    scripted = ScriptedDriver(max_agents=max_agents)
    learned = _CheckpointPolicy(job.checkpoint_path, obs_dim) if job.policy == "checkpoint" else None
    cols: dict[str, dict[str, list[Any]]] = {t: {} for t in ("episodes", "steps", "agents", "conditions")}

    def add(table: str, **values: Any) -> None:
        for key, value in values.items():
            cols[table].setdefault(key, []).append(value)

    def add_agents(episode: int, step: int) -> None:
        fa = frame_agents(env)
        for i, agent_id in enumerate(fa["ids"]):
            b = fa["boxes"][i]
            add("agents", episode=episode, step=step, agent_id=agent_id, type=_KIND_NAMES[int(fa["kinds"][i])],
                x=b[0], y=b[1], heading=b[2], length=2 * b[3], width=2 * b[4], speed=fa["speeds"][i],
                visible=bool(fa["visible"][i]))

    try:
        for episode, seed in zip(job.episodes, job.seeds, strict=True):
            action_rng = np.random.default_rng(derive_seed(job.run_seed, "rollout-random-policy", episode))
            if job.hint_spec is not None:  # the plan of env.reset(seed=seed), without a scripted prefix
                obs, info = env.reset(options={"episode_seed": seed, "density": job.density, "episode": episode})
            else:
                obs, info = env.reset(seed=seed)
            scripted.reset()
            if learned is not None:
                learned.reset()
            step, total, done = 0, 0.0, False
            while not done:
                ego = env.unwrapped.ego
                t = step * 0.1
                raw = obs[:raw_dim]
                add_agents(episode, step)
                if step % job.hint_period == 0:
                    cond = condition_from_obs(raw, job.scenario, job.density, max_agents)
                    add("conditions", episode=episode, step=step, time=t, condition_key=cond.key,
                        prompt_hash=cond.prompt_hash(job.template_version), condition_json=cond.canonical_json(),
                        **cond.fields)
                if job.policy == "scripted":
                    action = scripted(raw)
                elif job.policy == "random":
                    action = action_rng.uniform(-1.0, 1.0, size=2).astype(np.float32)
                else:
                    action = learned(obs)
                next_obs, reward, terminated, truncated, step_info = env.step(action)
                reward = step_info.get("env_reward", reward)  # the env's scalar (llm-reward's learner sees another)
                r = step_info["rewards"]
                add("steps", episode=episode, step=step, time=t, ego_x=ego.x, ego_y=ego.y,
                    ego_heading=ego.heading, ego_speed=ego.speed, ego_accel=ego.accel, ego_yaw_rate=ego.yaw_rate,
                    ego_steer=ego.steer, obs=np.asarray(raw, dtype=np.float32), action_throttle=float(action[0]),
                    action_steer=float(action[1]), reward=reward, reward_safety=r["safety"],
                    reward_efficiency=r["efficiency"], reward_comfort=r["comfort"], terminated=terminated,
                    truncated=truncated)
                total += reward
                obs = next_obs
                step += 1
                done = terminated or truncated
            metrics = step_info["metrics"]
            add("episodes", episode=episode, seed=seed, sumo_seed=info["sumo_seed"], scenario=job.scenario,
                density=job.density, policy=job.policy, outcome=step_info["outcome"], steps=step,
                **{"return": total}, **metrics)
    finally:
        env.close()

    from hcrmp_data.rollout.schemas import TABLES, arrow_schema

    out = {}
    for table, columns in cols.items():
        schema = arrow_schema(TABLES[table])
        out[table] = pa.table([pa.array(columns.get(f.name, []), type=f.type) for f in schema], schema=schema)
    return out
