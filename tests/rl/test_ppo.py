"""The PPO learner: config validation, the normalisation rule, reward plumbing, bootstrap, determinism."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from hcrmp_data.config import from_dict
from hcrmp_data.errors import ConfigError
from hcrmp_data.rl.advantages import ReturnScale, integrate_advantages
from hcrmp_data.rl.gae import gae
from hcrmp_data.rl.networks import NetworkConfig
from hcrmp_data.rl.policy import evaluate, load_policy
from hcrmp_data.rl.ppo import PPOConfig, make_vector_env, train
from hcrmp_data.rl.rollout_buffer import component_rewards, push_frame

TINY_NET = NetworkConfig(hidden_sizes=(16,), gru_size=0)


def tiny(**overrides: object) -> PPOConfig:
    base: dict[str, object] = dict(
        total_steps=256, n_envs=2, n_steps=64, n_epochs=2, minibatch_size=32, network=TINY_NET
    )
    return PPOConfig(**{**base, **overrides})  # type: ignore[arg-type]


def params(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def assert_bitwise_equal(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


# ---- config ---------------------------------------------------------------------------------


def test_config_from_dict_rejects_unknown_keys_and_nests_the_network() -> None:
    cfg = from_dict(PPOConfig, {"n_envs": 2, "n_steps": 32, "network": {"frames": 3, "hidden_sizes": [8]}})
    assert cfg.network == NetworkConfig(frames=3, hidden_sizes=(8,))
    with pytest.raises(ConfigError, match="unknown key 'gae_lamda'"):
        from_dict(PPOConfig, {"gae_lamda": 0.9})
    with pytest.raises(ConfigError, match="unknown key 'frame'"):
        from_dict(PPOConfig, {"network": {"frame": 2}})


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"minibatch_size": 48}, "minibatch_size"),
        ({"gamma": 1.5}, "gamma"),
        ({"n_envs": 0}, "n_envs"),
        ({"target_kl": 0.0}, "target_kl"),
        ({"reward_components": ("a", "b"), "critic_weights": (1.0,)}, "critic_weights"),
        ({"reward_components": ("a", "b"), "critic_weights": (0.7, 0.7)}, "critic_weights"),
        ({"reward_components": ("a", "a")}, "reward_components"),
    ],
)
def test_config_errors_name_the_field(overrides: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError, match=f"ppo.{field}"):
        tiny(**overrides)


def test_updates_round_up_to_whole_rollouts_like_sb3() -> None:
    cfg = PPOConfig(total_steps=100_000, n_envs=4, n_steps=1024)
    assert cfg.n_updates == 25 and cfg.n_updates * cfg.batch_size == 102_400


# ---- the scale rule ------------------------------------------------------------------------


def test_integrated_advantage_by_hand() -> None:
    # raw: (0.25 * 1 + 0.75 * 10, 0.5 * 3 + 0.5 * 10) = (7.75, 6.5); standardised: mean 7.125, std 0.625
    adv = np.array([[1.0, 3.0], [10.0, 10.0]])
    weights = np.array([[0.25, 0.75], [0.5, 0.5]])
    np.testing.assert_allclose(integrate_advantages(adv, weights, normalize=False), [7.75, 6.5])
    np.testing.assert_allclose(integrate_advantages(adv, weights, normalize=True), [1.0, -1.0], atol=1e-7)


def test_integrated_advantage_is_the_advantage_of_the_weighted_reward() -> None:
    """GAE is linear in the rewards: A_int of per-critic GAE == GAE of sum_i lambda_i r_i (Eq. 2)."""
    gen = np.random.default_rng(0)
    T, N = 64, 2
    rewards = np.stack([np.where(gen.random((T, N)) < 0.02, -10.0, -0.01),  # sparse, large: safety
                        gen.uniform(0.0, 0.1, (T, N)),  # dense: efficiency
                        -0.01 * gen.random((T, N))])  # noisy, small: comfort
    values = gen.normal(0, 1, (3, T, N))
    terminated, truncated = gen.random((T, N)) < 0.05, np.zeros((T, N), bool)
    zeros, last = np.zeros((3, T, N)), gen.normal(0, 1, (3, N))
    lam = np.array([0.6, 0.3, 0.1])
    per_critic, _ = gae(rewards, values, terminated, truncated, zeros, last, 0.99, 0.95)
    a_int = integrate_advantages(per_critic.reshape(3, -1), np.tile(lam, (T * N, 1)), normalize=False)
    weighted, _ = gae(np.tensordot(lam, rewards, 1), np.tensordot(lam, values, 1), terminated, truncated,
                      np.zeros((T, N)), lam @ last, 0.99, 0.95)
    np.testing.assert_allclose(a_int, weighted.reshape(-1), rtol=1e-10, atol=1e-12)

    # With critics that know nothing yet (V = 0), the comfort term's noise keeps its own small size in
    # A_int; a per-critic standardisation would have given it a tenth of the spread, as lambda_comfort.
    flat, _ = gae(rewards, zeros, terminated, truncated, zeros, np.zeros((3, N)), 0.99, 0.95)
    comfort = lam[2] * flat[2].reshape(-1)
    a_int = integrate_advantages(flat.reshape(3, -1), np.tile(lam, (T * N, 1)), normalize=False)
    assert comfort.std() < 0.01 * a_int.std()


def test_return_scale_tracks_the_discounted_return() -> None:
    gen = np.random.default_rng(1)
    rewards, dones = gen.normal(0.5, 1.0, (4000, 2)), gen.random((4000, 2)) < 0.01
    scale = ReturnScale(2, gamma=0.9)
    for t in range(0, 4000, 500):  # one rollout at a time
        scale.update(rewards[t : t + 500], dones[t : t + 500])
    returns, seen = np.zeros(2), []
    for r, d in zip(rewards, dones, strict=True):
        returns = 0.9 * returns + r
        seen.append(returns.copy())
        returns[d] = 0.0
    np.testing.assert_allclose(scale.var, np.var(seen), rtol=1e-3)  # Chan's update == the variance of all
    np.testing.assert_allclose(scale.mean, np.mean(seen), rtol=1e-3)
    restored = ReturnScale(2, gamma=0.9)
    restored.load(scale.state())
    assert restored.state() == scale.state()


# ---- frame windows and reward components ----------------------------------------------------


def test_push_frame_slides_and_restarts() -> None:
    window = np.repeat(np.array([[[1.0]], [[5.0]]], dtype=np.float32), 3, axis=1)  # [2 envs, J=3, 1]
    push_frame(window, np.array([[2.0], [6.0]], dtype=np.float32), np.array([False, False]))
    push_frame(window, np.array([[3.0], [9.0]], dtype=np.float32), np.array([False, True]))
    np.testing.assert_array_equal(window[0, :, 0], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(window[1, :, 0], [9.0, 9.0, 9.0])  # new episode: filled with its first obs


def testcomponent_rewards_come_from_final_info_on_the_ending_step(countdown) -> None:
    envs = make_vector_env([lambda: countdown(length=2), lambda: countdown(length=3)], "sync")
    envs.reset(seed=[1, 2])
    action = np.array([[0.5, 1.0], [-0.25, 1.0]], dtype=np.float32)
    for _ in range(2):  # the second step ends env 0: its info moves to final_info
        _, reward, term, trunc, infos = envs.step(action)
    done = term | trunc
    assert done.tolist() == [True, False] and "final_info" in infos
    out = component_rewards(infos, done, reward, ("progress", "unit"))
    np.testing.assert_allclose(out, [[0.5, -0.25], [1.0, 1.0]])
    np.testing.assert_allclose(component_rewards(infos, done, reward, ()), [[1.0, 1.0]])
    with pytest.raises(ConfigError, match="'speed' is not in info"):
        component_rewards(infos, done, reward, ("speed",))
    envs.close()


# ---- the learner on tiny budgets ------------------------------------------------------------


def value_of_last_step(ending: str, countdown) -> float:
    cfg = tiny(
        total_steps=64 * 30, n_envs=1, n_steps=64, n_epochs=10, minibatch_size=64, gamma=0.5,
        learning_rate=1e-2, network=NetworkConfig(hidden_sizes=(16,), gru_size=0),
    )
    model = train(cfg, [lambda: countdown(length=4, ending=ending, obs_extra=0)]).model
    with torch.no_grad():
        return float(model.values(torch.tensor([[[3 / 4]]]))[0, 0])


def test_truncation_is_bootstrapped_and_termination_is_not(countdown) -> None:
    # reward 1 per step, gamma 0.5. At the last step of an episode (t = 3):
    # truncated (time limit): the future still counts, V = 1 / (1 - 0.5) = 2
    # terminated: V = 1 (only the last reward)
    assert abs(value_of_last_step("truncate", countdown) - 2.0) < 0.25
    assert abs(value_of_last_step("terminate", countdown) - 1.0) < 0.25


def test_same_seed_twice_gives_bitwise_identical_parameters(pendulum_fn) -> None:
    cfg = tiny(seed=7, anneal_lr=True, target_kl=0.5, clip_range_vf=0.5)
    first = train(cfg, [pendulum_fn] * 2)
    second = train(cfg, [pendulum_fn] * 2)
    assert_bitwise_equal(params(first.model), params(second.model))
    assert [r.mean_return for r in first.curve] == [r.mean_return for r in second.curve]
    other = train(tiny(seed=8), [pendulum_fn] * 2)
    key = "actor_head.weight"
    assert not torch.equal(other.model.state_dict()[key], first.model.state_dict()[key])


def test_multi_critic_gru_run_is_deterministic_and_logs_per_critic(countdown) -> None:
    cfg = tiny(
        seed=3, reward_components=("progress", "crash", "unit"), critic_weights=(0.5, 0.3, 0.2),
        network=NetworkConfig(frames=3, hidden_sizes=(16,), gru_size=8),
    )
    fns = [lambda: countdown(length=5), lambda: countdown(length=7, ending="terminate")]
    first, second = train(cfg, fns), train(cfg, fns)
    assert_bitwise_equal(params(first.model), params(second.model))
    row = first.curve[-1]
    assert first.model.n_critics == 3 and len(row.value_loss) == 3 and len(row.explained_variance) == 3
    assert row.env_steps == 256 and row.update == 2 and row.episodes > 0
    assert set(row.to_dict(cfg.reward_components)) >= {"value_loss/crash", "explained_variance/unit"}


def test_weight_fn_per_step_matches_the_same_fixed_weights(countdown) -> None:
    cfg = tiny(seed=5, reward_components=("progress", "unit"), critic_weights=(0.8, 0.2))
    fns = [lambda: countdown(length=5)] * 2
    seen: list[tuple[int, ...]] = []

    def weight_fn(obs: np.ndarray, infos: dict) -> np.ndarray:
        seen.append(obs.shape)
        return np.tile([0.8, 0.2], (len(obs), 1))

    fixed = train(cfg, fns)
    dynamic = train(cfg, fns, weight_fn=weight_fn)
    assert len(seen) == cfg.n_updates * cfg.n_steps and seen[0] == (2, 2)
    assert_bitwise_equal(params(fixed.model), params(dynamic.model))
    with pytest.raises(ConfigError, match="weight_fn"):
        train(cfg, fns, weight_fn=lambda obs, infos: np.tile([0.9, 0.9], (len(obs), 1)))


def test_one_component_equal_to_the_reward_is_vanilla_ppo(countdown) -> None:
    fns = [lambda: countdown(length=5)] * 2
    vanilla = train(tiny(seed=2), fns)
    named = train(tiny(seed=2, reward_components=("unit",)), fns)  # unit == the scalar reward
    assert_bitwise_equal(params(vanilla.model), params(named.model))


def test_missing_reward_components_are_a_clear_error(pendulum_fn) -> None:
    with pytest.raises(ConfigError, match="no info\\['rewards'\\]"):
        train(tiny(reward_components=("safety",)), [pendulum_fn] * 2)


def test_resume_restores_the_learner_exactly_and_is_deterministic(tmp_path, countdown) -> None:
    fns = [lambda: countdown(length=5)] * 2
    ckpt = tmp_path / "run"
    head = train(tiny(seed=4, total_steps=128), fns, checkpoint_dir=ckpt)  # 1 update, then "killed"
    assert (ckpt / "last" / "manifest.json").is_file()

    # Nothing left to do: the resumed model is the saved one, bit for bit.
    shutil.copytree(ckpt, tmp_path / "same")
    same = train(tiny(seed=4, total_steps=128), fns, checkpoint_dir=tmp_path / "same", resume=True)
    assert_bitwise_equal(params(same.model), params(head.model))

    # Continuing twice from the same checkpoint gives the same bytes, and keeps the first curve row.
    runs = []
    for i in range(2):
        shutil.copytree(ckpt, tmp_path / f"copy{i}")
        cfg = tiny(seed=4, total_steps=256)
        runs.append(train(cfg, fns, checkpoint_dir=tmp_path / f"copy{i}", resume=True))
    assert_bitwise_equal(params(runs[0].model), params(runs[1].model))
    assert runs[0].curve[0] == head.curve[0] and len(runs[0].curve) == 2 and runs[0].env_steps == 256

    with pytest.raises(ConfigError, match="'gamma'"):
        train(tiny(seed=4, total_steps=256, gamma=0.5), fns, checkpoint_dir=ckpt, resume=True)
    with pytest.raises(ConfigError, match="no checkpoint"):
        train(tiny(seed=4), fns, checkpoint_dir=tmp_path / "nothing", resume=True)


def test_resume_refuses_another_observation_layout(tmp_path, countdown) -> None:
    train(tiny(seed=1, total_steps=128), [lambda: countdown(obs_extra=1)] * 2, checkpoint_dir=tmp_path)
    with pytest.raises(ConfigError, match="obs_dim=2, the env and config give 4"):
        train(tiny(seed=1), [lambda: countdown(obs_extra=3)] * 2, checkpoint_dir=tmp_path, resume=True)


def test_load_policy_gives_back_the_trained_actor(tmp_path, pendulum_fn) -> None:
    result = train(tiny(seed=6, total_steps=128), [pendulum_fn] * 2, checkpoint_dir=tmp_path)
    policy = load_policy(tmp_path / "last")
    assert_bitwise_equal(params(policy), params(result.model))
    seeds = [10_000, 10_001]
    assert evaluate(policy, pendulum_fn, seeds) == evaluate(result.model, pendulum_fn, seeds)


def test_async_workers_give_the_same_bytes_as_in_process_envs(pendulum_fn) -> None:
    sync = train(tiny(seed=9, total_steps=128), [pendulum_fn] * 2)
    spawned = train(tiny(seed=9, total_steps=128, vector_env="async"), [pendulum_fn] * 2)
    assert_bitwise_equal(params(sync.model), params(spawned.model))


def test_observation_statistics_count_every_observation_and_resume_with_the_weights(tmp_path, countdown) -> None:
    fns = [lambda: countdown(length=5)] * 2
    net = NetworkConfig(hidden_sizes=(16,), gru_size=0, normalize_obs=True)
    head = train(tiny(seed=4, total_steps=128, network=net), fns, checkpoint_dir=tmp_path / "run")
    stats = head.model.obs_norm
    assert stats.count.item() == pytest.approx(128 + 1e-4)  # one rollout of 2 envs x 64 steps
    assert stats.mean.abs().sum() > 0 and not torch.equal(stats.var, torch.ones_like(stats.var))  # off (0, 1)
    assert_bitwise_equal(params(load_policy(tmp_path / "run" / "last")), params(head.model))

    shutil.copytree(tmp_path / "run", tmp_path / "copy")
    resumed = train(tiny(seed=4, total_steps=256, network=net), fns, checkpoint_dir=tmp_path / "copy", resume=True)
    assert resumed.model.obs_norm.count.item() == pytest.approx(256 + 1e-4)
