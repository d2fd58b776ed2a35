"""Rollouts in SUMO: the four tables, episode seeds, conditions that carry information, determinism."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hcrmp_data.hints.conditions import Condition
from hcrmp_data.rollout import RolloutConfig, build_rollout, episode_seed
from hcrmp_data.sim.observation import obs_size


@pytest.fixture(scope="module")
def rollout(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    home = tmp_path_factory.mktemp("rollout")
    result = build_rollout(home, RolloutConfig(scenario="overtaking", density="low", episodes=2, seed=0))
    return home, result


def test_tables_are_consistent(rollout) -> None:  # noqa: ANN001
    _, result = rollout
    a = result.artifact
    assert a.kind == "rollout" and set(a.tables) == {"episodes", "steps", "agents", "conditions"}
    episodes = a.table("episodes").to_pylist()
    steps = a.table("steps")
    assert [e["episode"] for e in episodes] == [0, 1]
    assert [e["seed"] for e in episodes] == [episode_seed(0, 0), episode_seed(0, 1)]
    per_episode = np.bincount(steps.column("episode").to_numpy())
    assert per_episode.tolist() == [e["steps"] for e in episodes]
    for e in episodes:
        assert e["outcome"] in {"success", "collision", "off_road", "timeout"}
        assert math.isclose(e["TS"], e["steps"] * 0.1, rel_tol=1e-6) and e["policy"] == "scripted"
    s = steps.to_pydict()
    assert all(len(o) == obs_size() for o in s["obs"][:5])
    last = [i for i, (t, u) in enumerate(zip(s["terminated"], s["truncated"], strict=True)) if t or u]
    assert len(last) == 2  # exactly the last step of each episode ends it
    agents = a.table("agents").to_pydict()
    assert set(agents["type"]) <= {"vehicle", "pedestrian", "static"} and any(agents["visible"])
    assert not all(agents["visible"])
    assert a.summary["episodes"] == 2 and "SR" in a.summary["metrics"]


def test_conditions_every_hint_period_and_informative(rollout) -> None:  # noqa: ANN001
    _, result = rollout
    a = result.artifact
    cond = a.table("conditions").to_pydict()
    steps_per_episode = {e["episode"]: e["steps"] for e in a.table("episodes").to_pylist()}
    for ep, n in steps_per_episode.items():
        got = [st for e, st in zip(cond["episode"], cond["step"], strict=True) if e == ep]
        assert got == list(range(0, n, 10))
    for text, key, ph in zip(cond["condition_json"], cond["condition_key"], cond["prompt_hash"], strict=True):
        c = Condition.from_json(text)
        assert c.key == key and c.prompt_hash("hcrmp-prompt/1") == ph
    # informative: more than one condition per episode, not a function of (scenario, density)
    for ep in steps_per_episode:
        keys = {k for e, k in zip(cond["episode"], cond["condition_key"], strict=True) if e == ep}
        assert len(keys) > 3
    assert result.summary["distinct_conditions_per_episode"] > 3


def test_hints_vary_within_an_episode(rollout) -> None:  # noqa: ANN001
    from hcrmp_data.hints.cache import SemanticCache
    from hcrmp_data.hints.config import HintsConfig
    from hcrmp_data.hints.gen import gen_hints
    from hcrmp_data.kb.build import build_kb

    home, result = rollout
    kb = build_kb(home, embedder="hash").artifact.id
    generated = gen_hints(home, HintsConfig(), conditions=[result.artifact.id], kb=kb)
    info = generated.summary["informativeness"]
    assert info["distinct_conditions_per_episode"] > 3 and info["within_episode_weight_std"] > 0.01
    hints = generated.artifact
    cache = SemanticCache(hints, run_seed=0)
    safety: dict[int, list[float]] = {}
    for row in result.artifact.table("conditions").to_pylist():
        hint = cache.lookup(Condition.from_json(row["condition_json"]), row["episode"], row["step"])
        safety.setdefault(row["episode"], []).append(float(hint.weights[0]))
    assert cache.shares()["coverage"] == 1.0
    assert all(np.var(v) > 1e-4 for v in safety.values())  # the weights move within an episode


def test_same_config_same_id_and_content(tmp_path: Path) -> None:
    config = RolloutConfig(scenario="occluded_pedestrian", density="low", episodes=1, seed=3, workers=1)
    a = build_rollout(tmp_path / "a", config)
    b = build_rollout(tmp_path / "b", config)
    assert a.artifact.id == b.artifact.id
    assert a.artifact.manifest["content_hash"] == b.artifact.manifest["content_hash"]
    again = build_rollout(tmp_path / "a", config)
    assert not again.created and again.artifact.id == a.artifact.id
    types = set(a.artifact.table("agents").column("type").to_pylist())
    assert "static" in types  # parked cars at the curb
    assert a.artifact.id != build_rollout(tmp_path / "a", RolloutConfig(
        scenario="occluded_pedestrian", density="low", episodes=1, seed=4, workers=1)).artifact.id


def test_bad_config_names_the_field() -> None:
    from hcrmp_data.errors import ConfigError

    with pytest.raises(ConfigError, match="scenario"):
        RolloutConfig(scenario="roundabout")
    with pytest.raises(ConfigError, match="episodes"):
        RolloutConfig(episodes=0)


def test_unknown_policy_is_an_error(tmp_path: Path) -> None:
    from hcrmp_data.errors import ConfigError

    with pytest.raises(ConfigError, match="--policy"):
        build_rollout(tmp_path, RolloutConfig(policy="greedy", episodes=1))


def test_checkpoint_policy(tmp_path: Path) -> None:
    """A checkpoint directory written by the rl area drives the rollout through ``rl.policy.load_policy``."""
    import torch

    from hcrmp_data.config import to_dict
    from hcrmp_data.rl.checkpoint import capture_rng, save_checkpoint
    from hcrmp_data.rl.networks import ActorCritic
    from hcrmp_data.rl.ppo import PPOConfig

    config = PPOConfig()
    torch.manual_seed(0)
    model = ActorCritic(obs_size(), torch.tensor([-1.0, -1.0]), torch.tensor([1.0, 1.0]), 3, config.network)
    optimizer = torch.optim.Adam(model.parameters())
    layout = {"obs_dim": obs_size(), "act_dim": 2, "n_critics": 3, "frames": config.network.frames}
    ckpt = save_checkpoint(tmp_path / "ckpt", config=to_dict(config), model=model.state_dict(),
                           optimizer=optimizer.state_dict(), rng=capture_rng({}),
                           progress={"layout": layout, "update": 0, "env_steps": 0, "curve": []})
    result = build_rollout(tmp_path / "home", RolloutConfig(scenario="merging", density="low", episodes=1,
                                                            policy=str(ckpt), workers=1))
    episodes = result.artifact.table("episodes").to_pylist()
    assert episodes[0]["policy"] == "checkpoint" and episodes[0]["steps"] > 0
    assert result.artifact.config["policy"] == "checkpoint" and "checkpoint_manifest" in result.artifact.config
