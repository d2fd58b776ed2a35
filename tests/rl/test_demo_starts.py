"""Scripted-prefix starts: a share of training episodes begin where the scripted driver left off.

On real SUMO (one env in this process): the prefix moves the start, is drawn from the episode's seed,
never touches evaluation episodes, and is off at ``demo_starts = 0``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from hcrmp_data.errors import ConfigError
from hcrmp_data.rl.config import TrainConfig
from hcrmp_data.rl.envs import EnvSpec, HintEnv
from hcrmp_data.sim.env import HcrmpDrivingEnv
from hcrmp_data.sim.observation import NAV_FIELDS, obs_fields

TIME_LEFT = obs_fields().index(f"nav.{NAV_FIELDS[1]}")


@pytest.fixture
def sumo_env(tmp_path: Path) -> Iterator[HcrmpDrivingEnv]:
    env = HcrmpDrivingEnv("overtaking", "low", log_dir=tmp_path)
    yield env
    env.close()


def starts(env: HintEnv, episodes: int) -> list[tuple[float, float, float]]:
    """(time left, ego x, ego y) at each training episode's first observation."""
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=2) if k == 0 else env.reset()
        ego = env.unwrapped.ego
        out.append((float(obs[TIME_LEFT]), round(ego.x, 6), round(ego.y, 6)))
    return out


def test_prefix_moves_the_start_by_seed_and_never_in_evaluation(sumo_env: HcrmpDrivingEnv) -> None:
    env = HintEnv(sumo_env, EnvSpec("ppo", "overtaking", "low", 0, demo_starts=0.5))
    first = starts(env, 8)
    prefixed = [s for s in first if s[0] < 1.0]
    plain = [s for s in first if s[0] == 1.0]
    assert len(prefixed) == 3 and len(plain) == 5, first  # drawn from each episode's seed (0.5 each)
    assert all(s[1:] == (150.0, 1.6) for s in plain)  # the scenario's own start
    assert all(s[1] > 150.0 + 5.0 for s in prefixed)  # the scripted driver has driven on
    assert starts(env, 8) == first  # the same seed: the same prefixes

    obs, _ = env.reset(options={"episode_seed": 2**31 + 3})  # an evaluation episode
    assert obs[TIME_LEFT] == 1.0 and env.unwrapped.ego.x == 150.0


def test_no_prefix_at_zero(sumo_env: HcrmpDrivingEnv) -> None:
    env = HintEnv(sumo_env, EnvSpec("ppo", "overtaking", "low", 0, demo_starts=0.0))
    assert all(s == (1.0, 150.0, 1.6) for s in starts(env, 4))


@pytest.mark.parametrize(("field", "value"), [("demo_starts", 1.5), ("demo_starts", -0.1), ("demo_horizon", 1.5),
                                              ("demo_horizon", 0.0)])
def test_shares_outside_their_range_are_refused(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=f"train.{field}"):
        TrainConfig(method="ppo", **{field: value})
