"""The Gymnasium env over real SUMO: contract, determinism, termination, rewards, bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hcrmp_data.errors import ConfigError, SimulationError
from hcrmp_data.sim import ENV_IDS
from hcrmp_data.sim.env import InvalidActionError
from hcrmp_data.sim.observation import obs_fields, obs_size
from hcrmp_data.sim.rewards import COMPONENTS, TERMINAL_PENALTY, TIME_COST, RewardWeights
from hcrmp_data.sim.scripted import ScriptedDriver


@pytest.mark.parametrize("env_id", sorted(ENV_IDS.values()))
def test_every_registered_id_passes_check_env(env_id: str, tmp_path) -> None:  # noqa: ANN001
    env = gym.make(env_id, density="low", log_dir=tmp_path)
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_bev_observation_passes_check_env(make) -> None:  # noqa: ANN001
    env = make("occluded_pedestrian", "medium", observation_mode="vector+bev")
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert obs["bev"].shape == (3, 64, 64) and obs["bev"][0].any()  # road is drawn


def test_same_seed_twice_gives_identical_sequences(make) -> None:  # noqa: ANN001
    def run() -> tuple[list[np.ndarray], list[float]]:
        env = make("trilemma", "medium")
        driver = ScriptedDriver()
        obs, _ = env.reset(seed=11)
        observations, rewards = [obs], []
        for _ in range(120):
            obs, reward, terminated, truncated, _ = env.step(driver(obs))
            observations.append(obs)
            rewards.append(reward)
            if terminated or truncated:
                break
        env.close()
        return observations, rewards

    obs_a, rew_a = run()
    obs_b, rew_b = run()
    assert len(obs_a) == len(obs_b) and rew_a == rew_b
    assert all(np.array_equal(a, b) for a, b in zip(obs_a, obs_b, strict=True))
    # another seed is another episode
    env = make("trilemma", "medium")
    other, _ = env.reset(seed=12)
    assert not np.array_equal(other, obs_a[0])


def test_rewards_are_components_and_their_weighted_sum(make) -> None:  # noqa: ANN001
    weights = {"safety": 2.0, "efficiency": 0.5, "comfort": 1.5}
    env = make("overtaking", "low", reward_weights=weights)
    obs, _ = env.reset(seed=1)
    obs, reward, *_, info = env.step(np.array([0.5, 0.0], dtype=np.float32))
    assert set(info["rewards"]) == set(COMPONENTS)
    assert reward == pytest.approx(sum(weights[k] * info["rewards"][k] for k in COMPONENTS))
    assert info["rewards"]["efficiency"] > 0  # moving forward


def test_missing_reward_weight_is_an_error() -> None:
    with pytest.raises(ConfigError, match="'comfort' is missing"):
        RewardWeights.from_mapping({"safety": 1.0, "efficiency": 1.0})


@pytest.mark.parametrize("action", [[np.nan, 0.0], [0.0, 1.5], [0.1]])
def test_bad_actions_are_refused(make, action) -> None:  # noqa: ANN001
    env = make("merging", "low")
    env.reset(seed=0)
    with pytest.raises(InvalidActionError):
        env.step(np.array(action, dtype=np.float32))


def test_second_env_in_one_process_is_an_error(make) -> None:  # noqa: ANN001
    first = make("overtaking", "low")
    first.reset(seed=0)
    second = make("merging", "low")
    with pytest.raises(SimulationError, match="one per process"):
        second.reset(seed=0)
    first.step(np.zeros(2, dtype=np.float32))  # the first simulation was not replaced
    first.close()
    second.reset(seed=0)  # the slot is free again


def test_collision_terminates_with_metrics(make) -> None:  # noqa: ANN001
    env = make("overtaking", "low")
    env.reset(seed=2)
    info = {}
    for _ in range(400):  # full throttle into the slow truck ahead
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated and info["outcome"] == "collision"
    assert info["collided_with"] == ["slow.0"]
    assert info["metrics"]["CR"] == 1.0 and info["metrics"]["SR"] == 0.0
    assert info["rewards"]["safety"] == pytest.approx(-(TERMINAL_PENALTY + TIME_COST) / 3)  # its third of the task
    with pytest.raises(Exception, match="reset"):
        env.step(np.zeros(2, dtype=np.float32))


def test_leaving_the_road_terminates(make) -> None:  # noqa: ANN001
    env = make("overtaking", "low")
    env.reset(seed=2)
    for _ in range(200):
        _, _, terminated, truncated, info = env.step(np.array([0.2, -1.0], dtype=np.float32))
        if terminated or truncated:
            break
    assert info["outcome"] == "off_road" and terminated


def test_observation_layout_is_documented() -> None:
    assert len(obs_fields()) == obs_size() == 104
    assert obs_fields()[14] == "agent0.present"
