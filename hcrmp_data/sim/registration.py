"""Gymnasium ids and the two ways to build envs: one in this process, or many in worker processes."""

from __future__ import annotations

from functools import partial
from typing import Any

import gymnasium as gym

from hcrmp_data.sim.scenarios import check_names

ENV_IDS = {
    "overtaking": "hcrmp/Overtaking-v0",
    "merging": "hcrmp/Merging-v0",
    "trilemma": "hcrmp/Trilemma-v0",
    "occluded_pedestrian": "hcrmp/OccludedPedestrian-v0",
}
ENTRY_POINT = "hcrmp_data.sim.env:HcrmpDrivingEnv"


def register_envs() -> None:
    """Register every scenario id (idempotent); ``density=`` and the other env kwargs pass through make."""
    for scenario, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=ENTRY_POINT, kwargs={"scenario": scenario})


def make_env(scenario: str, density: str = "medium", **kwargs: Any) -> gym.Env:
    """One env in this process (libsumo: at most one live env per process)."""
    check_names(scenario, density)
    register_envs()
    return gym.make(ENV_IDS[scenario], density=density, **kwargs)


def _make_in_worker(scenario: str, density: str, kwargs: dict[str, Any]) -> gym.Env:
    from hcrmp_data.workers import exit_with_parent

    exit_with_parent()
    return make_env(scenario, density, **kwargs)


def make_vec_env(scenario: str, density: str = "medium", num_envs: int = 2, **kwargs: Any) -> gym.vector.VectorEnv:
    """``num_envs`` envs, each in its own spawned worker process (libsumo allows one simulation per process).

    The parent never imports libsumo; workers start with the ``spawn`` method so no simulator state is
    inherited. Resets are automatic (Gymnasium's next-step autoreset).
    """
    check_names(scenario, density)
    fns = [partial(_make_in_worker, scenario, density, dict(kwargs)) for _ in range(num_envs)]
    return gym.vector.AsyncVectorEnv(fns, context="spawn", shared_memory=True)
