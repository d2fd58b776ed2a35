"""Exploration noise correlated in time: the Beta marginal kept, the correlation there, white in a bare PPOConfig and
correlated steering, annealed, in the SUMO defaults."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import stats
from scipy.special import ndtri

from hcrmp_data.config import from_dict, to_dict
from hcrmp_data.errors import ConfigError
from hcrmp_data.rl.exploration import CopulaNoise
from hcrmp_data.rl.ppo import PPOConfig, train
from tests.rl.test_ppo import assert_bitwise_equal, params, tiny

ALPHA, BETA = 2.0, 5.0


def draws(rho: float, steps: int, n_envs: int = 4000) -> np.ndarray:
    """``[steps, n_envs]`` samples of the second action dimension under Beta(ALPHA, BETA); the first stays 0.5."""
    torch.manual_seed(0)
    noise = CopulaNoise.start((0.0, rho), act_dim=2, n_envs=n_envs)
    assert noise is not None
    conc = np.tile(np.array([[[3.0, 3.0], [ALPHA, BETA]]], np.float32), (n_envs, 1, 1))
    out = []
    for _ in range(steps):
        x = np.full((n_envs, 2), 0.5, np.float32)
        noise.resample(x, conc, 1e-6)
        assert (x[:, 0] == 0.5).all()  # a white dimension keeps the policy's own sample
        out.append(x[:, 1].copy())
    return np.stack(out)


def test_each_draw_has_the_beta_marginal() -> None:
    x = draws(0.8, steps=5)
    for step in x:
        assert stats.kstest(step, stats.beta(ALPHA, BETA).cdf).statistic < 0.03


def test_draws_are_correlated_in_time_as_rho_says() -> None:
    z = ndtri(stats.beta(ALPHA, BETA).cdf(draws(0.8, steps=4).astype(np.float64)))  # back to the AR(1) state
    lag1 = [np.corrcoef(z[t], z[t + 1])[0, 1] for t in range(3)]
    assert all(abs(r - 0.8) < 0.03 for r in lag1), lag1
    assert abs(np.corrcoef(z[0], z[3])[0, 1] - 0.8**3) < 0.04


def test_an_ended_episode_restarts_its_state_and_no_other() -> None:
    torch.manual_seed(1)
    noise = CopulaNoise.start((0.0, 0.9), act_dim=2, n_envs=3)
    assert noise is not None
    before = noise.z.copy()
    noise.restart(np.array([False, True, False]))
    assert noise.z[0] == before[0] and noise.z[2] == before[2] and noise.z[1] != before[1]


def test_white_everywhere_is_no_noise_object() -> None:
    assert CopulaNoise.start((), act_dim=2, n_envs=2) is None
    assert CopulaNoise.start((0.0, 0.0), act_dim=2, n_envs=2) is None


def test_the_field_is_left_out_of_the_config_dict_at_its_default() -> None:
    """So every id made before the field existed holds; set, it is part of the dict (and the id)."""
    assert "action_noise_rho" not in to_dict(PPOConfig())
    assert to_dict(PPOConfig(action_noise_rho=(0.0, 0.8)))["action_noise_rho"] == (0.0, 0.8)
    assert from_dict(PPOConfig, {"action_noise_rho": [0, 0.8]}).action_noise_rho == (0.0, 0.8)


@pytest.mark.parametrize("rho", [(1.0,), (-0.1, 0.5), (True, 0.0)])
def test_rho_outside_zero_to_one_is_an_error_naming_the_field(rho: tuple) -> None:
    with pytest.raises(ConfigError, match=r"ppo\.action_noise_rho\["):
        PPOConfig(action_noise_rho=rho)


def test_one_rho_per_action_dimension(countdown) -> None:
    with pytest.raises(ConfigError, match="ppo.action_noise_rho: 1 values for an action of 2 dimensions"):
        train(tiny(action_noise_rho=(0.5,)), [countdown] * 2)


def test_rho_zero_trains_the_same_bytes_as_white_noise_and_rho_changes_them(countdown) -> None:
    white = train(tiny(seed=4), [countdown] * 2)
    zero = train(tiny(seed=4, action_noise_rho=(0.0, 0.0)), [countdown] * 2)
    assert_bitwise_equal(params(white.model), params(zero.model))
    correlated = train(tiny(seed=4, action_noise_rho=(0.0, 0.8)), [countdown] * 2)
    again = train(tiny(seed=4, action_noise_rho=(0.0, 0.8)), [countdown] * 2)
    assert_bitwise_equal(params(correlated.model), params(again.model))
    key = "actor_head.weight"
    assert not torch.equal(correlated.model.state_dict()[key], white.model.state_dict()[key])


def test_anneal_takes_rho_linearly_to_zero_and_holds_it_there() -> None:
    torch.manual_seed(0)
    noise = CopulaNoise.start((0.0, 0.8), act_dim=2, n_envs=2)
    assert noise is not None
    for progress, rho in [(0.0, 0.8), (0.25, 0.6), (1.0, 0.0), (3.0, 0.0)]:
        noise.anneal(progress)
        assert noise.rho == pytest.approx([rho])
    assert noise.rho0 == pytest.approx([0.8])  # the configured rho is kept for the next update


def test_anneal_is_left_out_at_its_default_and_needs_a_rho() -> None:
    assert "action_noise_anneal" not in to_dict(PPOConfig(action_noise_rho=(0.0, 0.8)))
    assert to_dict(PPOConfig(action_noise_rho=(0.0, 0.8), action_noise_anneal=0.5))["action_noise_anneal"] == 0.5
    with pytest.raises(ConfigError, match=r"ppo\.action_noise_anneal: must lie in \[0, 1\]"):
        PPOConfig(action_noise_rho=(0.0, 0.8), action_noise_anneal=1.5)
    with pytest.raises(ConfigError, match="ppo.action_noise_anneal: there is no rho > 0 to anneal"):
        PPOConfig(action_noise_anneal=0.5)


def test_sumo_defaults_anneal_a_correlated_steering_and_white_noise_is_the_config_before() -> None:
    from hcrmp_data.rl.config import TrainConfig
    from hcrmp_data.rl.methods import get_method
    from hcrmp_data.rl.train_stage import resolve_ppo

    default = to_dict(resolve_ppo(TrainConfig(), get_method("hcrmp")))
    assert (default["action_noise_rho"], default["action_noise_anneal"]) == ((0.0, 0.8), 0.75)  # in every new id
    white = to_dict(resolve_ppo(TrainConfig(ppo={"action_noise_rho": [], "action_noise_anneal": 0}),
                                get_method("hcrmp")))
    assert white == {k: v for k, v in default.items() if k not in ("action_noise_rho", "action_noise_anneal")}


def test_an_annealed_run_is_its_own_deterministic_run(countdown) -> None:
    held = train(tiny(seed=4, action_noise_rho=(0.0, 0.8)), [countdown] * 2)
    annealed = train(tiny(seed=4, action_noise_rho=(0.0, 0.8), action_noise_anneal=0.5), [countdown] * 2)
    again = train(tiny(seed=4, action_noise_rho=(0.0, 0.8), action_noise_anneal=0.5), [countdown] * 2)
    assert_bitwise_equal(params(annealed.model), params(again.model))
    key = "actor_head.weight"
    assert not torch.equal(annealed.model.state_dict()[key], held.model.state_dict()[key])


def test_an_env_share_correlates_the_first_envs_and_leaves_the_rest_white() -> None:
    torch.manual_seed(0)
    n = 4000
    noise = CopulaNoise.start((0.0, 0.8), act_dim=2, n_envs=n, env_share=0.5)
    assert noise is not None and noise.on[:, 0].tolist() == [1.0] * (n // 2) + [0.0] * (n // 2)
    conc = np.tile(np.array([[[3.0, 3.0], [ALPHA, BETA]]], np.float32), (n, 1, 1))
    out = []
    for _ in range(2):
        x = np.full((n, 2), 0.5, np.float32)
        noise.resample(x, conc, 1e-6)
        out.append(ndtri(stats.beta(ALPHA, BETA).cdf(x[:, 1].astype(np.float64))))
    correlated = np.corrcoef(out[0][: n // 2], out[1][: n // 2])[0, 1]
    white = np.corrcoef(out[0][n // 2:], out[1][n // 2:])[0, 1]
    assert abs(correlated - 0.8) < 0.04 and abs(white) < 0.06, (correlated, white)
    assert stats.kstest(out[1][n // 2:], stats.norm.cdf).statistic < 0.04  # the white envs keep the marginal


def test_env_share_is_left_out_at_its_default_and_checked() -> None:
    assert "action_noise_env_share" not in to_dict(PPOConfig(action_noise_rho=(0.0, 0.8)))
    cfg = PPOConfig(n_envs=4, action_noise_rho=(0.0, 0.8), action_noise_env_share=0.5)
    assert to_dict(cfg)["action_noise_env_share"] == 0.5
    for share in (0.0, 1.5, 0.1):  # 0.1 of 4 envs rounds to none
        with pytest.raises(ConfigError, match=r"ppo\.action_noise_env_share: must lie in \(0, 1\]"):
            PPOConfig(n_envs=4, action_noise_rho=(0.0, 0.8), action_noise_env_share=share)
    with pytest.raises(ConfigError, match="ppo.action_noise_env_share: there is no rho > 0 to share out"):
        PPOConfig(n_envs=4, action_noise_env_share=0.5)


def test_a_full_env_share_trains_the_same_bytes_and_a_half_share_other_ones(countdown) -> None:
    held = train(tiny(seed=4, action_noise_rho=(0.0, 0.8)), [countdown] * 2)
    full = train(tiny(seed=4, action_noise_rho=(0.0, 0.8), action_noise_env_share=1.0), [countdown] * 2)
    assert_bitwise_equal(params(held.model), params(full.model))
    half = train(tiny(seed=4, action_noise_rho=(0.0, 0.8), action_noise_env_share=0.5), [countdown] * 2)
    key = "actor_head.weight"
    assert not torch.equal(half.model.state_dict()[key], held.model.state_dict()[key])
