"""Rollouts: episodes of a policy in the SUMO envs, written as one artifact with four tables.

``build_rollout(home, RolloutConfig(...))`` runs the episodes in spawned worker processes (libsumo
allows one simulation per process and is never imported here) and writes ``episodes``, ``steps``,
``agents`` and ``conditions`` (the hint-period conditions of ``hcrmp_data.hints.conditions``).
Names are resolved lazily so that importing the package (the CLI does) loads nothing heavy.
"""

from __future__ import annotations

from typing import Any

__all__ = ["FORMAT_VERSION", "ROLLOUT_KIND", "RolloutConfig", "build_rollout", "episode_seed"]


def __getattr__(name: str) -> Any:
    if name == "RolloutConfig":
        from hcrmp_data.rollout.config import RolloutConfig

        return RolloutConfig
    if name in __all__:
        from hcrmp_data.rollout import build

        return getattr(build, name)
    raise AttributeError(f"module 'hcrmp_data.rollout' has no attribute {name!r}")
