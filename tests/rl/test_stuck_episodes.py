"""With ``stuck_limit`` set, standing training episodes end as failures; evaluation runs to the time limit.

On real SUMO (one env in this process), with the brake held from the start: the car stops, and a
training episode ends ``stuck_limit`` seconds later with the crash's penalty on every component.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from hcrmp_data.errors import ConfigError
from hcrmp_data.names import COMPONENTS
from hcrmp_data.rl.config import TrainConfig
from hcrmp_data.rl.envs import STUCK_SPEED, EnvSpec, HintEnv
from hcrmp_data.sim.env import HcrmpDrivingEnv
from hcrmp_data.sim.rewards import TERMINAL_PENALTY
from hcrmp_data.sim.scenarios import SPECS
from hcrmp_data.sim.sumo import STEP_LENGTH

BRAKE = np.array([-1.0, 0.0], np.float32)


@pytest.fixture
def sumo_env(tmp_path: Path) -> Iterator[HcrmpDrivingEnv]:
    env = HcrmpDrivingEnv("overtaking", "low", log_dir=tmp_path)
    yield env
    env.close()


def brake_until_done(env: HintEnv) -> tuple[int, int, dict]:
    """Hold the brake: (steps, steps at which the ego first stood, the last step's info)."""
    steps, stood_at = 0, -1
    while True:
        _, _, terminated, truncated, info = env.step(BRAKE)
        steps += 1
        if stood_at < 0 and env.unwrapped.ego.speed < STUCK_SPEED:
            stood_at = steps
        if terminated or truncated:
            return steps, stood_at, info


def test_a_standing_training_episode_ends_with_the_crash_penalty(sumo_env: HcrmpDrivingEnv) -> None:
    env = HintEnv(sumo_env, EnvSpec("mc-ppo", "overtaking", "low", 0, stuck_limit=10.0))
    env.reset(seed=1)
    steps, stood_at, info = brake_until_done(env)
    assert info["outcome"] == "stuck"
    assert steps == stood_at - 1 + round(10.0 / STEP_LENGTH)  # 10 s of standing, counted from the first
    for c in COMPONENTS:  # a third of the failure in each critic's reward, as a crash (sim.rewards)
        assert info["rewards"][c] == pytest.approx(-TERMINAL_PENALTY / 3, abs=0.05)


def test_evaluation_and_a_zero_limit_run_to_the_time_limit(sumo_env: HcrmpDrivingEnv) -> None:
    limit = round(SPECS["overtaking"].time_limit / STEP_LENGTH)
    env = HintEnv(sumo_env, EnvSpec("ppo", "overtaking", "low", 0, stuck_limit=10.0))
    env.reset(options={"episode_seed": 2**31 + 1})  # an evaluation episode
    steps, _, info = brake_until_done(env)
    assert (steps, info["outcome"]) == (limit, "timeout")

    env = HintEnv(sumo_env, EnvSpec("ppo", "overtaking", "low", 0, stuck_limit=0.0))
    env.reset(seed=1)
    steps, _, info = brake_until_done(env)
    assert (steps, info["outcome"]) == (limit, "timeout")


@pytest.mark.parametrize("value", [-1.0, float("nan"), "10"])
def test_a_negative_limit_is_refused(value: object) -> None:
    with pytest.raises(ConfigError, match="train.stuck_limit"):
        TrainConfig(method="ppo", stuck_limit=value)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [-0.1, 1.5, float("nan"), "0.5"])
def test_a_timeout_penalty_outside_0_1_is_refused(value: object) -> None:
    with pytest.raises(ConfigError, match="train.timeout_penalty"):
        TrainConfig(method="ppo", timeout_penalty=value)  # type: ignore[arg-type]


@pytest.mark.parametrize(("field", "value"), [("stuck_limit", 5.0), ("stuck_limit", 10.0), ("demo_starts", 0.0),
                                              ("demo_horizon", 0.25), ("timeout_penalty", 0.0)])
def test_the_episode_fields_enter_the_checkpoint_id(tmp_path: Path, field: str, value: float) -> None:
    """A run with other standing or prefix settings trains other weights, so it must not find this one's."""
    from hcrmp_data.rl.train_stage import train_spec

    base = TrainConfig(method="ppo", scenario="overtaking", density="low", steps=1024)
    other = TrainConfig(method="ppo", scenario="overtaking", density="low", steps=1024, **{field: value})
    assert train_spec(tmp_path, base, None)[0].id != train_spec(tmp_path, other, None)[0].id
    assert train_spec(tmp_path, base, None)[0].config[field] == getattr(base, field)


def test_the_time_limit_ends_a_training_episode_with_its_penalty(sumo_env: HcrmpDrivingEnv) -> None:
    """``timeout_penalty``: the time limit terminates a training episode (the time left is observed) with that
    share of the crash's penalty on every component; evaluation episodes are truncated as before."""
    limit = round(SPECS["overtaking"].time_limit / STEP_LENGTH)
    env = HintEnv(sumo_env, EnvSpec("ppo", "overtaking", "low", 0, timeout_penalty=0.5))
    env.reset(seed=1)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(BRAKE)
        steps += 1
        if terminated or truncated:
            break
    assert (steps, info["outcome"], terminated, truncated) == (limit, "timeout", True, False)
    for c in COMPONENTS:
        assert info["rewards"][c] == pytest.approx(-0.5 * TERMINAL_PENALTY / 3, abs=0.05)
    env.reset(options={"episode_seed": 2**31 + 1})
    while True:
        _, _, terminated, truncated, info = env.step(BRAKE)
        if terminated or truncated:
            break
    assert (terminated, truncated) == (False, True)



@pytest.mark.parametrize(("last_step", "outcome", "share"), [(-1, "stuck", 1.0), (0, "timeout", 0.5)])
def test_standing_and_the_time_limit_never_both_pay(sumo_env: HcrmpDrivingEnv, last_step: int, outcome: str,
                                                     share: float) -> None:
    """Both options on, the standing limit timed to run out one step before the time limit, or on its step:
    one failure is paid, the stuck one before the limit, the timeout's on it (the time limit truncates first)."""
    limit = round(SPECS["overtaking"].time_limit / STEP_LENGTH)
    env = HintEnv(sumo_env, EnvSpec("ppo", "overtaking", "low", 0))
    env.reset(seed=1)
    _, stood_at, _ = brake_until_done(env)
    stuck_limit = (limit + last_step - stood_at + 1) * STEP_LENGTH  # the standing count reaches it then
    env = HintEnv(sumo_env, EnvSpec("ppo", "overtaking", "low", 0, stuck_limit=stuck_limit, timeout_penalty=0.5))
    env.reset(seed=1)
    steps, _, info = brake_until_done(env)
    assert (steps, info["outcome"]) == (limit + last_step, outcome)
    for c in COMPONENTS:
        assert info["rewards"][c] == pytest.approx(-share * TERMINAL_PENALTY / 3, abs=0.05)
