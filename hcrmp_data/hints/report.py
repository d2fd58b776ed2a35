"""Coverage and informativeness of a condition grid and its hints, measured by replaying rollouts.

Coverage alone rewards a grid so coarse it collapses to (scenario, density): every lookup would hit
and the hints would say nothing the scenario name does not. So both are reported, per rollout:

* ``coverage``: share of the replay's lookups whose condition the hints artifact holds (exact hits);
* ``distinct_conditions_per_episode``: mean number of different conditions an episode goes through;
* ``within_episode_weight_std``: mean over episodes of the std of the safety weight the policy gets
  (through the SCM, fallbacks included) along the episode; 0 would mean the weights are constant;
* ``distinct_conditions`` and the SCM outcome shares.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np


def replay_report(hints: Any, rollouts: Sequence[Any], run_seed: int = 0,
                  home: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Replay every rollout's conditions through a fresh SemanticCache and measure the figures above."""
    from hcrmp_data.hints.cache import SemanticCache
    from hcrmp_data.hints.conditions import Condition
    from hcrmp_data.store import Artifact, Store

    store = Store(home)
    cache = SemanticCache(hints, run_seed=run_seed, home=home)
    per_episode: dict[tuple[str, int], list[tuple[int, float]]] = {}
    for ref in rollouts:
        artifact = ref if isinstance(ref, Artifact) else store.open(ref)
        rows = artifact.table("conditions", columns=["episode", "step", "condition_json"]).to_pylist()
        for row in rows:
            cond = Condition.from_json(row["condition_json"])
            hint = cache.lookup(cond, row["episode"], row["step"])
            per_episode.setdefault((artifact.id, row["episode"]), []).append((cond.key, float(hint.weights[0])))
    distinct = [len({k for k, _ in v}) for v in per_episode.values()]
    stds = [float(np.std([w for _, w in v])) for v in per_episode.values()]
    keys = {k for v in per_episode.values() for k, _ in v}
    shares = cache.shares()
    return {
        "lookups": cache.lookups,
        "episodes": len(per_episode),
        "coverage": shares["coverage"],
        "distinct_conditions": len(keys),
        "distinct_conditions_per_episode": float(np.mean(distinct)) if distinct else 0.0,
        "within_episode_weight_std": float(np.mean(stds)) if stds else 0.0,
        "shares": {k: v for k, v in shares.items() if k != "coverage"},
    }
