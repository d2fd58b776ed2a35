"""Methods, the hint wrapper (on a fake driving env: no SUMO), the bootstrap and the eval seeds."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pyarrow as pa
import pytest

from hcrmp_data.errors import ConfigError
from hcrmp_data.rl.envs import EnvSpec, HintEnv, equal_fallback_rows
from hcrmp_data.rl.eval_stage import EVAL_SEED_FLAG, eval_seeds
from hcrmp_data.rl.methods import METHODS, curriculum_density, get_method
from hcrmp_data.rl.stats import bootstrap_ci
from hcrmp_data.rl.train_stage import misses_table

RAW = 14 + 9 * 10  # the vector observation with 10 agent slots


class FakeDrivingEnv(gym.Env):
    """Accepts ``options["plan"]`` like HcrmpDrivingEnv; ends after ``length`` steps; records plans."""

    def __init__(self, length: int = 35) -> None:
        self.observation_space = gym.spaces.Box(-10.0, 10.0, (RAW,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.length, self.t, self.plans = length, 0, []

    def _obs(self) -> np.ndarray:
        o = np.zeros(RAW, np.float32)
        o[0], o[5], o[10] = 0.3 + 0.01 * self.t, 25.0 / 30.0, 2.0 / 3.0  # speed, limit, two lanes
        return o

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):  # noqa: ANN201
        super().reset(seed=seed)
        self.plans.append(options["plan"])
        self.t = 0
        return self._obs(), {}

    def step(self, action):  # noqa: ANN001, ANN201
        self.t += 1
        rewards = {"safety": -0.1, "efficiency": 0.2, "comfort": -0.05}
        done = self.t >= self.length
        return self._obs(), 0.05, False, done, {"rewards": rewards}


@dataclass
class FakeHint:
    outcome: str
    scenario_vec: np.ndarray
    object_vec: np.ndarray
    weights: np.ndarray


class FakeSource:
    """Every second lookup is late; delivered hints have weights (0.6, 0.3, 0.1)."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, int]] = []

    def lookup(self, condition: Any, episode: int, step: int) -> FakeHint:
        self.calls.append((episode, step))
        late = len(self.calls) % 2 == 0
        return FakeHint("late->fallback" if late else "delivered", np.ones(4, np.float32) * 0.5,
                        np.ones(9, np.float32) * 0.25, np.array([0.2, 0.5, 0.3] if late else [0.6, 0.3, 0.1]))

    def lookups_table(self) -> pa.Table:
        return pa.table({"outcome": ["delivered"] * len(self.calls)})


def wrapped(method: str, **kw: Any) -> tuple[HintEnv, FakeSource]:
    source = FakeSource()
    spec = EnvSpec(method, "overtaking", kw.pop("density", "low"), 0, hints="unused", **kw)
    env = HintEnv(FakeDrivingEnv(), spec, source_factory=lambda s, t, r: source)
    env._table = object()  # the fake source needs no hints table
    return env, source


def test_every_method_is_named_and_unknown_is_an_error() -> None:
    assert set(METHODS) == {"ppo", "mc-ppo", "hcrmp", "hcrmp-no-asr", "hcrmp-no-csa", "hcrmp-no-scm", "llm-reward",
                            "vlm-reward", "curriculum-ppo"}
    with pytest.raises(ConfigError, match="unknown method.*hcrmp"):
        get_method("hcrmpp")
    assert get_method("hcrmp").hint_dim == 16 and get_method("hcrmp-no-asr").hint_dim == 3
    assert get_method("ppo").hint_dim == 0 and get_method("ppo").reward_components == ()
    assert get_method("mc-ppo").weights == "equal" and not get_method("mc-ppo").needs_hints
    assert get_method("hcrmp-no-csa").retrieval is False and get_method("hcrmp").retrieval is True
    from hcrmp_data.cli.train import METHOD_NAMES

    assert METHOD_NAMES == tuple(METHODS)  # --help lists them without importing the methods module


def test_curriculum_schedule_by_thirds() -> None:
    assert [curriculum_density(p) for p in (0.0, 0.32, 0.34, 0.66, 0.67, 1.0)] == [
        "low", "low", "medium", "medium", "high", "high"]


@pytest.mark.parametrize(("method", "extra"), [("hcrmp", 16), ("hcrmp-no-asr", 3), ("ppo", 0), ("llm-reward", 0)])
def test_observation_layout(method: str, extra: int) -> None:
    env, _ = wrapped(method)
    obs, info = env.reset(seed=1)
    assert obs.shape == (RAW + extra,) == env.observation_space.shape
    assert np.isclose(env.hint_weights.sum(), 1.0)
    assert ("hint_weights" in info) == get_method(method).needs_hints


def test_hint_held_over_the_period_and_appended_before_stacking() -> None:
    env, source = wrapped("hcrmp", hint_period=10)
    obs, info = env.reset(seed=3)
    assert source.calls == [(0, 0)]
    np.testing.assert_allclose(obs[-3:], [0.6, 0.3, 0.1], rtol=1e-6)  # lambda last
    np.testing.assert_allclose(obs[RAW:RAW + 4], 0.5)  # then the 4 scenario entries after the raw state
    for t in range(1, 25):
        obs, *_ , info = env.step(np.zeros(2, np.float32))
        if t < 10:
            np.testing.assert_allclose(info["hint_weights"], [0.6, 0.3, 0.1])  # held between periods
    assert [s for _, s in source.calls] == [0, 10, 20]
    np.testing.assert_allclose(info["hint_weights"], [0.6, 0.3, 0.1])  # third lookup delivered again


def test_no_scm_replaces_late_hints_by_equal_weights_and_no_asr() -> None:
    env, _ = wrapped("hcrmp-no-scm", hint_period=10)
    env.reset(seed=3)
    for _ in range(10):
        obs, *_, info = env.step(np.zeros(2, np.float32))
    np.testing.assert_allclose(info["hint_weights"], 1 / 3)  # the second lookup was late
    np.testing.assert_allclose(obs[RAW:RAW + 13], 0.0)
    cached, _ = wrapped("hcrmp", hint_period=10)
    cached.reset(seed=3)
    for _ in range(10):
        *_, info = cached.step(np.zeros(2, np.float32))
    np.testing.assert_allclose(info["hint_weights"], [0.2, 0.5, 0.3])  # hcrmp keeps the cache's fallback


def test_llm_reward_is_the_hint_weighted_sum() -> None:
    env, _ = wrapped("llm-reward")
    env.reset(seed=0)
    _, reward, *_, info = env.step(np.zeros(2, np.float32))
    assert reward == pytest.approx(0.6 * -0.1 + 0.3 * 0.2 + 0.1 * -0.05) and info["env_reward"] == 0.05
    plain, _ = wrapped("ppo")
    plain.reset(seed=0)
    assert plain.step(np.zeros(2, np.float32))[1] == 0.05  # other methods keep the env's reward


def test_episode_seeds_densities_and_ids() -> None:
    env, _ = wrapped("ppo", density="mixed", index=1, n_envs=3)
    env.reset(seed=5)
    ids = []
    for _ in range(12):
        ids.append(env._episode_id)
        env.reset()
    inner = env.env
    seeds = [p.seed for p in inner.plans]
    assert all(0 <= s < 2**31 for s in seeds) and len(set(seeds)) == len(seeds)
    assert {p.density for p in inner.plans} == {"low", "medium", "high"}
    assert ids[:3] == [1, 4, 7]  # k * n_envs + index: unique across envs
    again, _ = wrapped("ppo", density="mixed", index=1, n_envs=3)
    again.reset(seed=5)
    assert again.env.plans[0].seed == seeds[0]


def test_curriculum_env_follows_the_budget() -> None:
    env, _ = wrapped("curriculum-ppo", total_steps=2 * 35 * 6, n_envs=2)  # 35-step episodes, 2 envs: 6 per env
    env.reset(seed=0)
    for _ in range(5):
        for _ in range(35):
            env.step(np.zeros(2, np.float32))
        env.reset()
    # episode k starts after k * 70 run steps of 420: shares 0, 1/6, 2/6, 3/6, 4/6, 5/6
    assert [p.density for p in env.env.plans] == ["low", "low", "medium", "medium", "high", "high"]


def test_eval_seeds_are_disjoint_from_training_and_shared() -> None:
    seeds = eval_seeds("overtaking", "medium", 50)
    assert all(s >= EVAL_SEED_FLAG for s, _ in seeds) and len({s for s, _ in seeds}) == 50
    assert seeds == eval_seeds("overtaking", "medium", 50)
    assert {d for _, d in eval_seeds("merging", "mixed", 30)} == {"low", "medium", "high"}


def test_bootstrap_is_seed_level() -> None:
    g = np.random.default_rng(0)
    # two training seeds with very different means: the seed-level CI must be much wider than the pooled one
    two = np.stack([g.normal(0.0, 1.0, 40), g.normal(10.0, 1.0, 40)])
    mean, lo, hi = bootstrap_ci(two, 2000, 0.95, seed=1)
    pooled = bootstrap_ci(two.reshape(1, -1), 2000, 0.95, seed=1)
    assert mean == pytest.approx(two.mean()) and lo < mean < hi
    assert (hi - lo) > 3 * (pooled[2] - pooled[1])
    assert bootstrap_ci(two, 2000, 0.95, seed=1) == (mean, lo, hi)  # deterministic
    assert bootstrap_ci(np.full((3, 5), 2.0), 500, 0.95, seed=0) == (2.0, 2.0, 2.0)


def test_misses_table_and_equal_fallback_rows() -> None:
    from hcrmp_data.hints.conditions import FIELDS, Condition
    from hcrmp_data.hints.schemas import LOOKUPS, arrow_schema

    cond = Condition(tuple(0 for _ in FIELDS))
    rows = [{"run_seed": 0, "episode": 0, "step": s, "prompt_hash": "p", "condition_key": cond.key,
             "scenario": "overtaking", "density": "low", "outcome": o, "sample": 0, "latency_ms": 1.0,
             "source_prompt_hash": "q", "source_sample": 1, "distance": 0.5, "bank_size": 1, "safety": 0.7,
             "efficiency": 0.2, "comfort": 0.1} for s, o in ((0, "delivered"), (10, "miss->fallback"),
                                                            (20, "miss->fallback"))]
    table = pa.Table.from_pylist(rows, schema=arrow_schema(LOOKUPS))
    misses = misses_table(table).to_pylist()
    assert misses == [{"prompt_hash": "p", "condition_key": cond.key, "condition_json": cond.canonical_json(),
                       "count": 2}]
    patched = equal_fallback_rows(table).to_pylist()
    assert patched[0]["safety"] == 0.7 and patched[1]["safety"] == pytest.approx(1 / 3)
    assert patched[1]["source_prompt_hash"] is None and patched[1]["source_sample"] == -1


def test_config_errors_name_the_field() -> None:
    from hcrmp_data.config import from_dict
    from hcrmp_data.rl.config import TrainConfig
    from hcrmp_data.rl.train_stage import resolve_ppo

    with pytest.raises(ConfigError, match="unknown method"):
        TrainConfig(method="dqn")
    with pytest.raises(ConfigError, match="ppo.seed"):
        TrainConfig(ppo={"seed": 3})
    with pytest.raises(ConfigError, match="n_stepz"):
        resolve_ppo(TrainConfig(ppo={"n_stepz": 3}), get_method("ppo"))
    with pytest.raises(ConfigError, match="vector_env"):
        resolve_ppo(TrainConfig(ppo={"vector_env": "sync"}), get_method("ppo"))
    with pytest.raises(ConfigError, match="bogus"):
        from_dict(TrainConfig, {"bogus": 1})


def test_fast_collection_path_is_bitwise_the_distribution_path() -> None:
    import torch

    from hcrmp_data.rl.networks import ActorCritic, NetworkConfig

    model = ActorCritic(7, torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 2.0]), 2, NetworkConfig(frames=3, gru_size=8))
    frames = torch.randn(64, 3, 7)
    with torch.no_grad():
        torch.manual_seed(0)
        dist = model.distribution(frames)
        x = dist.sample().clamp(1e-6, 1 - 1e-6)
        logp = model.log_prob(dist, x)
        torch.manual_seed(0)
        x2, logp2 = model.act(frames)
    assert torch.equal(x, x2) and torch.equal(logp, logp2)


def test_reflection_rule_moves_weight_to_what_failed() -> None:
    from hcrmp_data.hints.reflection import feedback_shares, rule_factors
    from hcrmp_data.rl.train_stage import reflect_weights

    w = np.array([[0.4, 0.4, 0.2]])
    crashed_outcomes = {"collision": 3, "off_road": 1, "success": 0, "timeout": 0}
    assert feedback_shares(crashed_outcomes) == {"safety": 1.0, "efficiency": 0.0, "comfort": 0.0}
    crashed = reflect_weights(w, rule_factors(crashed_outcomes))
    assert crashed[0, 0] > 0.4 and np.isclose(crashed.sum(), 1.0)
    slow = reflect_weights(w, rule_factors({"timeout": 2, "success": 2}))
    assert slow[0, 1] > 0.4 > slow[0, 0]
    same = reflect_weights(w, rule_factors({"success": 5}))
    np.testing.assert_allclose(same, w)
