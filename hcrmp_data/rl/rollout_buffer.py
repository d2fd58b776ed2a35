"""What one PPO rollout stores, where the envs stand between rollouts, and how each critic's reward is read.

Time-major like CleanRL's buffers: ``[T, N, ...]`` for T steps of N envs; arrays with one entry per
critic lead with the critic axis, ``[C, T, N]``, the layout ``gae`` takes. The networks see the last J
observations of each env (``frames``); the window restarts, filled with the first observation, at
every episode boundary.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from hcrmp_data.errors import ConfigError

if TYPE_CHECKING:
    from hcrmp_data.rl.exploration import CopulaNoise


@dataclass
class RolloutBuffer:
    """One rollout of T steps from N envs, reused from update to update."""

    frames: NDArray[np.float32]  # [T, N, J, obs_dim] the window each action was drawn from
    x: NDArray[np.float32]  # [T, N, A] clamped Beta samples in [eps, 1 - eps] (what is stored and scored)
    conc: NDArray[np.float32]  # [T, N, A, 2] the Beta's (alpha, beta) each x was drawn from
    weights: NDArray[np.float64]  # [T, N, C] lambda of each step
    rewards: NDArray[np.float64]  # [C, T, N] each critic's reward
    scalar: NDArray[np.float64]  # [T, N] the env's scalar reward: what the return scale tracks
    terminated: NDArray[np.bool_]  # [T, N]
    truncated: NDArray[np.bool_]  # [T, N]
    final_values: NDArray[np.float32]  # [C, T, N] V(real final obs), read only where truncated
    logp: NDArray[np.float32]  # [T, N] log-density of x under the policy that drew it
    values: NDArray[np.float32]  # [C, T, N] V(frames)
    last_values: NDArray[np.float32]  # [C, N] V of the windows after the last step

    @classmethod
    def empty(cls, steps: int, n_envs: int, frames: int, obs_dim: int, act_dim: int, critics: int) -> RolloutBuffer:
        T, N, C = steps, n_envs, critics
        return cls(
            frames=np.zeros((T, N, frames, obs_dim), dtype=np.float32),
            x=np.zeros((T, N, act_dim), dtype=np.float32),
            conc=np.zeros((T, N, act_dim, 2), dtype=np.float32),
            weights=np.zeros((T, N, C), dtype=np.float64),
            rewards=np.zeros((C, T, N), dtype=np.float64),
            scalar=np.zeros((T, N), dtype=np.float64),
            terminated=np.zeros((T, N), dtype=bool),
            truncated=np.zeros((T, N), dtype=bool),
            final_values=np.zeros((C, T, N), dtype=np.float32),
            logp=np.zeros((T, N), dtype=np.float32),
            values=np.zeros((C, T, N), dtype=np.float32),
            last_values=np.zeros((C, N), dtype=np.float32),
        )

    @property
    def dones(self) -> NDArray[np.bool_]:
        return self.terminated | self.truncated


@dataclass
class EnvCursor:
    """Where the N envs stand between rollouts: collection continues their episodes from here."""

    obs: NDArray[Any]  # [N, obs_dim] the current observations
    infos: dict[str, Any]  # the infos returned with them (the Semantic Cache reads the hint from here)
    window: NDArray[np.float32]  # [N, J, obs_dim] the last J observations, oldest first
    episode_return: NDArray[np.float64]  # [N] scalar return of each running episode so far
    noise: CopulaNoise | None = None  # the exploration noise's state per env, where it is correlated in time

    @classmethod
    def start(cls, obs: NDArray[Any], infos: dict[str, Any], frames: int,
              noise: CopulaNoise | None = None) -> EnvCursor:
        """The cursor after ``envs.reset``: every window filled with its first observation."""
        window = np.repeat(np.asarray(obs, dtype=np.float32)[:, None], frames, axis=1)
        return cls(obs, infos, window, np.zeros(len(window)), noise)


def push_frame(window: NDArray[np.float32], obs: NDArray[Any], restart: NDArray[np.bool_]) -> None:
    """Slide each env's window ``[n_envs, J, obs_dim]`` by one frame, in place; refill restarted envs."""
    if window.shape[1] > 1:
        window[:, :-1] = window[:, 1:]
    window[:, -1] = obs
    if restart.any():
        window[restart] = obs[restart][:, None]


def component_rewards(
    infos: dict[str, Any], done: NDArray[np.bool_], reward: NDArray[np.floating], names: Sequence[str]
) -> NDArray[np.float64]:
    """Per-critic rewards ``[n_critics, n_envs]``: the scalar reward, or ``info["rewards"][name]``."""
    if not names:
        return np.asarray(reward, dtype=np.float64)[None]
    out = np.empty((len(names), len(reward)), dtype=np.float64)
    final = infos.get("final_info", {})
    for i in range(len(reward)):
        source = final if done[i] else infos
        rewards = source.get("rewards")
        if not isinstance(rewards, dict) or not source.get("_rewards", np.zeros(len(reward), bool))[i]:
            raise ConfigError(
                f"ppo.reward_components={list(names)}: env {i} returned no info['rewards'] dict; "
                "the env must report each reward component, or set reward_components = []"
            )
        for c, name in enumerate(names):
            if name not in rewards:
                raise ConfigError(
                    f"ppo.reward_components: {name!r} is not in info['rewards'] "
                    f"(the env reports {sorted(k for k in rewards if not k.startswith('_'))})"
                )
            out[c, i] = rewards[name][i]
    return out


__all__ = ["EnvCursor", "RolloutBuffer", "component_rewards", "push_frame"]
