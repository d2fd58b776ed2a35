"""From the critics' rewards to the actor's advantage: reward scaling and the integrated advantage (Eq. 2).

Scale rule: lambda weights the critics' advantages *on their rewards' own scale*, so ``A_int`` is the
advantage of the lambda-weighted reward ``sum_i lambda_i r_i`` (GAE is linear in the rewards), and the
integrated ``A_int`` is then standardised over the rollout batch, as SB3 and CleanRL standardise a single
advantage. A terminal penalty keeps the weight its size gives it, and a noisy small term (comfort) stays
small. ``ReturnScale`` divides every critic's reward by one shared running scale, the standard deviation
of the discounted return of the env's scalar reward (SB3's ``VecNormalize``, CleanRL's
``NormalizeReward``): the value targets stay near unit scale and the components keep their ratios.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hcrmp_data.errors import ConfigError
from hcrmp_data.rl.moments import merge_moments


def check_weights(weights: NDArray[np.floating], where: str) -> None:
    """lambda must be finite, >= 0 and sum to 1 per row (the paper's simplex constraint)."""
    w = np.asarray(weights, dtype=np.float64)
    if not np.isfinite(w).all() or (w < 0).any() or not np.allclose(w.sum(-1), 1.0, atol=1e-5):
        raise ConfigError(f"{where}: weights must be finite, >= 0 and sum to 1 per step; got {w.tolist()}")


def integrate_advantages(
    advantages: NDArray[np.floating], weights: NDArray[np.floating], normalize: bool
) -> NDArray[np.float64]:
    """A_int = sum_i lambda_i * A_i over a batch (Eq. 2), per the module's scale rule.

    Args:
        advantages: ``[n_critics, B]`` per-critic advantages of one rollout batch, on their rewards' scale.
        weights: ``[B, n_critics]`` lambda of each sample.
        normalize: standardise the integrated advantage over the batch.
    """
    a_int = (np.asarray(weights, dtype=np.float64).T * np.asarray(advantages, dtype=np.float64)).sum(axis=0)
    if normalize:
        a_int = (a_int - a_int.mean()) / (a_int.std() + 1e-8)
    return a_int


class ReturnScale:
    """The running std of the discounted return of the scalar reward, SB3's ``VecNormalize`` rule.

    Each env keeps its discounted return ``G = gamma * G + r`` (reset after an episode ends); the
    variance of every G seen so far is tracked with Chan's parallel update, one batch per rollout.
    ``scale`` is what every critic's reward is divided by.
    """

    def __init__(self, n_envs: int, gamma: float) -> None:
        self.gamma = gamma
        self.returns = np.zeros(n_envs)
        self.mean, self.var, self.count = 0.0, 1.0, 1e-4

    def update(self, rewards: NDArray[np.floating], dones: NDArray[np.bool_]) -> None:
        """Fold one rollout's scalar rewards ``[T, N]`` and episode ends ``[T, N]`` into the statistics."""
        seen = np.empty_like(np.asarray(rewards, dtype=np.float64))
        for t in range(len(rewards)):
            self.returns = self.returns * self.gamma + rewards[t]
            seen[t] = self.returns
            self.returns[dones[t]] = 0.0
        self.mean, self.var, self.count = merge_moments(self.mean, self.var, self.count, float(seen.mean()),
                                                        float(seen.var()), seen.size)

    @property
    def scale(self) -> float:
        return math.sqrt(self.var + 1e-8)

    def state(self) -> dict[str, Any]:
        return {"returns": self.returns.tolist(), "mean": self.mean, "var": self.var, "count": self.count}

    def load(self, state: dict[str, Any]) -> None:
        self.returns = np.asarray(state["returns"], dtype=np.float64)
        self.mean, self.var, self.count = float(state["mean"]), float(state["var"]), float(state["count"])


__all__ = ["ReturnScale", "check_weights", "integrate_advantages"]
