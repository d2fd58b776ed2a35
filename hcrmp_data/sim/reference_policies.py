"""Reference policies a learned one must beat, and a runner for them on given traffic plans.

``bench learn`` judges a checkpoint by its evaluation SR beside three policies that learn nothing:

    scripted  ``ScriptedDriver`` (IDM + MOBIL-like lane changes): what hand-written rules reach
    zero      action [0, 0] every step: keeps the reset speed with a straight wheel (drives blind)
    brake     action [-1, 0] every step: full brake to a stop, then stands (never collides by itself)

A learned policy that is no better than ``zero`` or ``brake`` has learned to exploit the reward, not
to drive. The episodes run on exactly the plans evaluation uses (``(plan seed, density)`` pairs,
e.g. ``rl.eval_stage.eval_seeds``; ``make_plan`` as ``rl.envs.HintEnv.reset`` builds them), so the rows
are paired with the checkpoints' episode by episode. Each task runs in a spawned worker process
(libsumo: one simulation per process, never in the parent).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hcrmp_data.errors import ConfigError
from hcrmp_data.workers import spawn_pool

REFERENCE_POLICIES = ("scripted", "zero", "brake")
ZERO_ACTION = (0.0, 0.0)  # no throttle, no brake, straight wheel
BRAKE_ACTION = (-1.0, 0.0)  # full brake, straight wheel (speed clips at 0: no reversing)


class Policy(Protocol):
    """What a reference policy offers: a per-episode reset and an action per observation."""

    def reset(self) -> None: ...

    def __call__(self, obs: np.ndarray) -> np.ndarray: ...


class ConstantPolicy:
    """The same action every step, whatever the observation (``zero`` and ``brake``)."""

    def __init__(self, action: Sequence[float]) -> None:
        self._action = np.asarray(action, dtype=np.float32)
        if self._action.shape != (2,) or np.any(np.abs(self._action) > 1.0):
            raise ConfigError(f"a constant policy needs 2 values in [-1, 1], got {list(action)}")

    def reset(self) -> None:
        return None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self._action.copy()


def make_reference_policy(name: str, max_agents: int | None = None) -> Policy:
    """The named reference policy (``REFERENCE_POLICIES``); an unknown name is an error listing them."""
    if name == "zero":
        return ConstantPolicy(ZERO_ACTION)
    if name == "brake":
        return ConstantPolicy(BRAKE_ACTION)
    if name == "scripted":
        from hcrmp_data.sim.scripted import ScriptedDriver

        return ScriptedDriver() if max_agents is None else ScriptedDriver(max_agents=max_agents)
    raise ConfigError(f"reference policy {name!r}: choose one of {', '.join(REFERENCE_POLICIES)}")


@dataclass(frozen=True)
class ReferenceTask:
    """One policy's episodes in one cell (picklable: it crosses the spawn boundary)."""

    scenario: str
    density: str  # the cell's density (each plan carries its own, for ``mixed`` evaluations)
    policy: str  # a name of REFERENCE_POLICIES
    plans: tuple[tuple[int, str], ...]  # (plan seed, density) per episode, e.g. rl.eval_stage.eval_seeds
    log_dir: str  # SUMO's message logs

    def __post_init__(self) -> None:
        if self.policy not in REFERENCE_POLICIES:
            raise ConfigError(f"reference policy {self.policy!r}: choose one of {', '.join(REFERENCE_POLICIES)}")
        if not self.plans:
            raise ConfigError("reference episodes: give at least one (plan seed, density)")


def run_reference_task(task: ReferenceTask) -> dict[str, Any]:
    """Run the task's episodes in this (spawned worker) process, one simulation at a time.

    Returns ``{"episodes": [{"episode", "seed", "density", "outcome", "steps", SR, CR, ...}],
    "wall_s"}``; ``wall_s`` is this process's wall time for the episodes (env start included).
    """
    from hcrmp_data.rollout.worker import pin_env_threads
    from hcrmp_data.sim.drive import play_episode
    from hcrmp_data.sim.registration import make_env
    from hcrmp_data.sim.scenarios import make_plan

    pin_env_threads(1)
    t0 = time.perf_counter()
    env = make_env(task.scenario, task.density, log_dir=task.log_dir)
    policy = make_reference_policy(task.policy, env.unwrapped.max_agents)
    episodes = []
    try:
        for j, (seed, density) in enumerate(task.plans):
            policy.reset()
            info, steps = play_episode(env, policy, options={"plan": make_plan(task.scenario, density, int(seed))})
            episodes.append({"episode": j, "seed": int(seed), "density": density, "outcome": info["outcome"],
                             "steps": steps, **{k: float(v) for k, v in info["metrics"].items()}})
    finally:
        env.close()
    return {"episodes": episodes, "wall_s": time.perf_counter() - t0}


def run_references(tasks: Sequence[ReferenceTask], workers: int = 2,
                   progress: Callable[[ReferenceTask], None] | None = None) -> list[dict[str, Any]]:
    """Every task's result (``run_reference_task``), in task order, over ``workers`` spawned processes."""
    if workers < 1:
        raise ConfigError(f"--jobs {workers}: need at least 1 worker process (libsumo never runs in the parent)")
    if not tasks:
        return []
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    with spawn_pool(min(workers, len(tasks))) as pool:
        futures = {pool.submit(run_reference_task, task): i for i, task in enumerate(tasks)}
        for future in as_completed(futures):
            i = futures[future]
            results[i] = future.result()
            if progress is not None:
                progress(tasks[i])
    return [r for r in results if r is not None]


__all__ = ["BRAKE_ACTION", "REFERENCE_POLICIES", "ZERO_ACTION", "ConstantPolicy", "ReferenceTask",
           "make_reference_policy", "run_reference_task", "run_references"]
