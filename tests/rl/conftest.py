"""Tiny envs for the learner's tests: fast, deterministic, with reward components in info."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest


class CountdownEnv(gym.Env[np.ndarray, np.ndarray]):
    """Observes ``[t / length, noise]``; reward 1 per step; the episode ends after ``length`` steps.

    ``ending="truncate"`` cuts it (a time limit: the future is bootstrapped, so V = 1 / (1 - gamma)
    everywhere); ``ending="terminate"`` ends it for real (V = (1 - gamma^steps_left) / (1 - gamma)).
    ``info["rewards"]`` splits the reward into ``progress`` (the action's first coordinate, dense)
    and ``crash`` (-20 with probability 0.02: sparse and large), plus ``unit`` (always 1).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, length: int = 4, ending: str = "truncate", obs_extra: int = 1) -> None:
        self.length, self.ending = length, ending
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (1 + obs_extra,), np.float32)
        low, high = np.array([-1.0, 0.0], np.float32), np.array([1.0, 2.0], np.float32)
        self.action_space = gym.spaces.Box(low, high)
        self.t = 0

    def _obs(self) -> np.ndarray:
        noise = self.np_random.normal(size=self.observation_space.shape[0] - 1)
        return np.concatenate([[self.t / self.length], noise]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray):
        self.t += 1
        crash = -20.0 if self.np_random.random() < 0.02 else 0.0
        rewards = {"progress": float(action[0]), "crash": crash, "unit": 1.0}
        ended = self.t >= self.length
        terminated = ended and self.ending == "terminate"
        truncated = ended and self.ending == "truncate"
        return self._obs(), 1.0, terminated, truncated, {"rewards": rewards}


@pytest.fixture
def countdown() -> type[CountdownEnv]:
    return CountdownEnv


def pendulum() -> gym.Env:
    return gym.make("Pendulum-v1")


@pytest.fixture
def pendulum_fn():
    return pendulum
