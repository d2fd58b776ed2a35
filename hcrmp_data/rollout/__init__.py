"""Rollouts: episodes of a policy in the SUMO envs, written as one artifact with four tables.

``build_rollout(home, RolloutConfig(...))`` runs the episodes in spawned worker processes (libsumo
allows one simulation per process and is never imported here) and writes ``episodes``, ``steps``,
``agents`` and ``conditions`` (the hint-period conditions of ``hcrmp_data.hints.conditions``).
"""

from __future__ import annotations

from hcrmp_data.rollout.build import (
    FORMAT_VERSION,
    ROLLOUT_KIND,
    RolloutConfig,
    RolloutResult,
    build_rollout,
    episode_seed,
)

__all__ = ["FORMAT_VERSION", "ROLLOUT_KIND", "RolloutConfig", "RolloutResult", "build_rollout", "episode_seed"]
