"""Generalized Advantage Estimation as a pure function, for one critic or many.

Gymnasium separates the two ways an episode ends, and so does this function:

* ``terminated``: the MDP reached a terminal state; its value is 0 and nothing is bootstrapped.
* ``truncated``: the episode was cut (time limit); the state still had a future, so the value of
  the *real* final observation is bootstrapped. A vector env has already autoreset that env, so
  the observation the caller holds is the next episode's first one; the caller therefore passes
  ``final_values`` (the critic's value of ``info["final_obs"]``) for those steps.

The end of the rollout itself is a truncation of the same kind, bootstrapped with ``last_values``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray


class GAEResult(NamedTuple):
    """Advantages and the value targets (returns = advantages + values), same shape as ``values``."""

    advantages: NDArray[np.float64]
    returns: NDArray[np.float64]


def gae(
    rewards: ArrayLike,
    values: ArrayLike,
    terminated: ArrayLike,
    truncated: ArrayLike,
    final_values: ArrayLike,
    last_values: ArrayLike,
    gamma: float,
    gae_lambda: float,
) -> GAEResult:
    """GAE(gamma, lambda) over a rollout of ``T`` steps from ``N`` envs, for any number of critics.

    Shapes: ``rewards``, ``values`` and ``final_values`` are ``[..., T, N]``, where the optional
    leading axes are critics (e.g. ``[C, T, N]``); ``terminated`` and ``truncated`` are ``[T, N]``
    and shared by all critics; ``last_values`` is ``[..., N]``. Row ``t`` describes the transition
    from the observation at ``t`` through the reward at ``t``.

    Args:
        rewards: reward of each transition (one component per critic).
        values: V(s_t) of the observation the action was taken in.
        terminated: True where the transition ended the episode in a terminal state.
        truncated: True where the episode was cut; ignored where ``terminated`` is also True.
        final_values: V of the real final observation; read only where truncated and not
            terminated (other entries may hold anything finite or NaN).
        last_values: V of the observation after the last step, bootstrapping the rollout cut.
        gamma: discount factor in [0, 1].
        gae_lambda: GAE lambda in [0, 1]; 1 gives Monte-Carlo returns, 0 one-step TD.

    Returns:
        ``GAEResult(advantages, returns)``, float64, shape of ``values``.
    """
    r = np.asarray(rewards, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    fv = np.asarray(final_values, dtype=np.float64)
    lv = np.asarray(last_values, dtype=np.float64)
    term = np.asarray(terminated, dtype=bool)
    trunc = np.asarray(truncated, dtype=bool)
    if not 0.0 <= gamma <= 1.0 or not 0.0 <= gae_lambda <= 1.0:
        raise ValueError(f"gamma and gae_lambda must lie in [0, 1], got {gamma}, {gae_lambda}")
    if r.shape != v.shape or fv.shape != v.shape:
        raise ValueError(f"rewards {r.shape}, values {v.shape}, final_values {fv.shape} must match")
    if v.ndim < 2 or term.shape != v.shape[-2:] or trunc.shape != v.shape[-2:]:
        raise ValueError(f"terminated/truncated must be [T, N] = {v.shape[-2:]}, got {term.shape}")
    if lv.shape != v.shape[:-2] + v.shape[-1:]:
        raise ValueError(f"last_values must be {v.shape[:-2] + v.shape[-1:]}, got {lv.shape}")
    bootstrapped_trunc = trunc & ~term
    if not np.isfinite(np.where(bootstrapped_trunc, fv, 0.0)).all():
        raise ValueError("final_values must be finite wherever truncated is True and terminated False")

    steps = v.shape[-2]
    advantages = np.zeros_like(v)
    next_advantage = np.zeros_like(lv)
    next_value = lv
    for t in reversed(range(steps)):
        # Value of what followed step t: the next row's V, the real final obs' V, or 0 at a terminal.
        bootstrap = np.where(bootstrapped_trunc[t], fv[..., t, :], next_value)
        bootstrap = np.where(term[t], 0.0, bootstrap)
        delta = r[..., t, :] + gamma * bootstrap - v[..., t, :]
        episode_ended = term[t] | trunc[t]
        next_advantage = delta + gamma * gae_lambda * np.where(episode_ended, 0.0, next_advantage)
        advantages[..., t, :] = next_advantage
        next_value = v[..., t, :]
    return GAEResult(advantages, advantages + v)
