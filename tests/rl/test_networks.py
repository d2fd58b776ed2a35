"""The Beta policy stays finite at its bounds, the GRU sees its window, critics are independent,
observations normalise."""

from __future__ import annotations

import pytest
import torch

from hcrmp_data.errors import ConfigError
from hcrmp_data.rl.networks import ActorCritic, NetworkConfig, ObservationNormalizer

LOW, HIGH = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 2.0])


def make(obs_dim: int = 3, n_critics: int = 2, **cfg: object) -> ActorCritic:
    torch.manual_seed(0)
    return ActorCritic(obs_dim, LOW, HIGH, n_critics, NetworkConfig(**cfg))  # type: ignore[arg-type]


def test_beta_parameters_are_at_least_one_even_for_extreme_inputs() -> None:
    model = make(frames=2)
    frames = torch.randn(64, 2, 3) * 1e4
    dist = model.distribution(frames)
    assert (dist.concentration1 >= 1).all() and (dist.concentration0 >= 1).all()


def test_clamped_samples_score_finite_log_probs_at_the_bounds() -> None:
    model = make()
    eps = model.cfg.beta_eps
    with torch.no_grad():
        model.actor_head.bias.copy_(torch.tensor([30.0, -30.0, -30.0, 30.0]))  # mass piled on 1 and 0
    frames = torch.zeros(256, 1, 3)
    x = model.sample(frames)
    assert (x >= eps).all() and (x <= 1 - eps).all()
    dist = model.distribution(frames)
    assert torch.isfinite(model.log_prob(dist, x)).all()
    bounds = torch.tensor([[eps, 1 - eps], [1 - eps, eps]]).repeat(128, 1)
    assert torch.isfinite(model.log_prob(dist, bounds)).all()


def test_actions_map_onto_the_box_and_the_mean_is_deterministic() -> None:
    model = make(gru_size=8, frames=3)
    frames = torch.randn(10, 3, 3)
    torch.testing.assert_close(model.to_env_action(torch.zeros(1, 2)), LOW[None])
    torch.testing.assert_close(model.to_env_action(torch.ones(1, 2)), HIGH[None])
    dist = model.distribution(frames)
    mean = model.mean_action(frames)
    torch.testing.assert_close(mean, dist.concentration1 / (dist.concentration1 + dist.concentration0))
    torch.testing.assert_close(model.mean_action(frames), mean)
    action = model.to_env_action(mean)
    assert (action >= LOW).all() and (action <= HIGH).all()


@pytest.mark.parametrize("gru_size", [0, 16])
@pytest.mark.parametrize("frames", [1, 4])
def test_shapes_for_any_window_and_critic_count(gru_size: int, frames: int) -> None:
    model = make(obs_dim=5, n_critics=3, gru_size=gru_size, frames=frames)
    window = torch.randn(7, frames, 5)
    assert model.values(window).shape == (3, 7)
    assert model.sample(window).shape == (7, 2)
    assert model.n_critics == 3


def test_gru_output_depends_on_older_frames() -> None:
    model = make(gru_size=16, frames=3)
    window = torch.randn(4, 3, 3)
    changed = window.clone()
    changed[:, 0] += 1.0  # only the oldest frame
    assert not torch.allclose(model.values(window), model.values(changed))
    assert not torch.allclose(model.distribution(window).mean, model.distribution(changed).mean)


def test_critics_and_actor_have_independent_parameters() -> None:
    model = make(n_critics=3, gru_size=8, frames=2)
    model.values(torch.randn(5, 2, 3))[1].sum().backward()
    grads = {name: p.grad for name, p in model.named_parameters()}
    touched = {name for name, g in grads.items() if g is not None and g.abs().sum() > 0}
    assert touched and all(name.startswith(("critic_trunks.1.", "critic_heads.1.")) for name in touched)


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ConfigError, match="network.frames"):
        NetworkConfig(frames=0)
    with pytest.raises(ConfigError, match="network.gru_size"):
        NetworkConfig(gru_size=-1)
    with pytest.raises(ConfigError, match="network.activation"):
        NetworkConfig(activation="gelu")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="network.hidden_sizes"):
        NetworkConfig(hidden_sizes=())
    with pytest.raises(ConfigError, match="network.init_concentration"):
        NetworkConfig(init_concentration=1.0)


def test_init_concentration_sets_the_starting_spread() -> None:
    frames = torch.randn(256, 1, 3)
    default = make().distribution(frames)
    narrow = make(init_concentration=8.0).distribution(frames)
    for param in (narrow.concentration1, narrow.concentration0):  # the head's tiny weights move it by < 1%
        torch.testing.assert_close(param, torch.full_like(param, 8.0), rtol=0.01, atol=0.0)
    torch.testing.assert_close(default.concentration1.mean(), torch.tensor(1.0 + 0.6931), rtol=0.01, atol=0.0)
    assert (narrow.stddev < 0.52 * default.stddev).all()  # Beta(8, 8): std 0.121 of [0, 1], against 0.239


def test_observation_statistics_merge_batches_like_one_pass_and_zero_a_constant_entry() -> None:
    model = make(normalize_obs=True)
    assert make().obs_norm is None
    torch.manual_seed(1)
    obs = torch.randn(3000, 3, dtype=torch.float64) * torch.tensor([0.1, 20.0, 0.0]) + torch.tensor([1.0, -5.0, 7.0])
    for chunk in obs.split(700):  # uneven batches, as rollouts of any length
        model.obs_norm.update(chunk)
    torch.testing.assert_close(model.obs_norm.mean, obs.mean(0), rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(model.obs_norm.var, obs.var(0, unbiased=False), rtol=1e-4, atol=1e-5)  # the 1e-4 prior
    z = model.normalized(obs[:1000].float())
    torch.testing.assert_close(z[:, :2].mean(0), torch.zeros(2), atol=0.1, rtol=0.0)
    torch.testing.assert_close(z[:, :2].std(0), torch.ones(2), atol=0.1, rtol=0.0)
    assert z[:, 2].abs().max() < 1e-3  # the constant entry reads ~0, whatever its value (7)
    assert model.normalized(torch.full((1, 3), 1e6)).max() == ObservationNormalizer.clip


def test_observation_statistics_travel_in_the_state_dict() -> None:
    trained, fresh = make(normalize_obs=True, frames=2), make(normalize_obs=True, frames=2)
    trained.obs_norm.update(torch.randn(50, 3) * 4.0 + 2.0)
    frames = torch.randn(8, 2, 3)
    assert not torch.equal(trained.values(frames), fresh.values(frames))
    fresh.load_state_dict(trained.state_dict())  # what load_policy and resume do
    assert torch.equal(fresh.values(frames), trained.values(frames))
    assert torch.equal(fresh.distribution(frames).mean, trained.distribution(frames).mean)
    with pytest.raises(RuntimeError, match="obs_norm"):  # a checkpoint from before normalize_obs
        make(normalize_obs=True, frames=2).load_state_dict(make(frames=2).state_dict())
