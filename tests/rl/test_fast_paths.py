"""The learner's fast paths give the bits of the plain torch code they replace (training bytes are pinned)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from hcrmp_data.rl.envs import OneEnvVector
from hcrmp_data.rl.networks import ActorCritic, NetworkConfig, beta_entropy, beta_log_prob
from hcrmp_data.rl.ppo import _clip_grad_norm

LOW, HIGH = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 2.0])


def make(obs_dim: int = 5, n_critics: int = 2, **cfg: object) -> ActorCritic:
    torch.manual_seed(0)
    return ActorCritic(obs_dim, LOW, HIGH, n_critics, NetworkConfig(**cfg))  # type: ignore[arg-type]


@pytest.mark.parametrize("cfg", [{"gru_size": 0, "frames": 1}, {"gru_size": 0, "frames": 3, "activation": "relu"},
                                 {"gru_size": 8, "frames": 3}])
def test_encoder_forward_is_the_sequential_forward(cfg: dict[str, object]) -> None:
    model = make(**cfg)
    frames = torch.randn(9, model.cfg.frames, 5)
    for trunk in (model.actor_trunk, *model.critic_trunks):
        flat = frames.flatten(1) if trunk.gru is None else frames
        expected = trunk.mlp(flat) if trunk.gru is None else trunk.gru(trunk.mlp(flat))[1][0]
        assert torch.equal(trunk(frames), expected)
    # and the whole policy: the distribution objects' parameters are the stacked concentration
    dist = model.distribution(frames)
    conc = model.concentration(frames)
    assert torch.equal(conc[..., 0], dist.concentration1) and torch.equal(conc[..., 1], dist.concentration0)


def test_rollout_scored_at_once_equals_each_step_scored_alone() -> None:
    model = make(gru_size=8, frames=2)
    steps = []
    with torch.no_grad():
        torch.manual_seed(1)
        for _ in range(300):  # one env, one draw per step, as collection does
            steps.append(model.draw(torch.randn(1, 2, 5) * 3.0))
        x = torch.stack([s[0] for s in steps])  # [T, 1, A]
        conc = torch.stack([s[1] for s in steps])  # [T, 1, A, 2]
        batched = beta_log_prob(conc, x)
        for t, (x_t, conc_t) in enumerate(steps):
            assert torch.equal(batched[t], beta_log_prob(conc_t, x_t))
            dist = torch.distributions.Beta(conc_t[..., 0], conc_t[..., 1], validate_args=False)
            assert torch.equal(batched[t], dist.log_prob(x_t).sum(-1))
        torch.manual_seed(1)
        x_act, logp_act = model.act(torch.randn(1, 2, 5) * 3.0)
    assert torch.equal(x_act, x[0]) and torch.equal(logp_act, batched[0])


def _grads(model: ActorCritic) -> list[torch.Tensor]:
    return [torch.zeros(0) if p.grad is None else p.grad.clone() for p in model.parameters()]


def test_beta_formulas_match_the_distribution_in_value_and_gradient() -> None:
    frames, x = torch.randn(64, 1, 5), torch.rand(64, 2).clamp(1e-6, 1 - 1e-6)
    a = make()
    dist = a.distribution(frames)
    (dist.log_prob(x).sum(-1).mean() - 0.1 * dist.entropy().sum(-1).mean()).backward()
    b = make()
    conc = b.concentration(frames)
    lp, ent = beta_log_prob(conc, x), beta_entropy(conc)
    assert torch.equal(lp, dist.log_prob(x).sum(-1)) and torch.equal(ent, dist.entropy().sum(-1))
    (lp.mean() - 0.1 * ent.mean()).backward()
    assert all(torch.equal(g, h) for g, h in zip(_grads(a), _grads(b), strict=True))


def test_leaving_a_zero_weighted_entropy_out_of_the_graph_changes_no_gradient() -> None:
    frames, x = torch.randn(64, 1, 5), torch.rand(64, 2).clamp(1e-6, 1 - 1e-6)
    adv = torch.randn(64)
    grads = []
    for with_entropy in (True, False):
        model = make()
        conc = model.concentration(frames)
        ratio = (beta_log_prob(conc, x) - 0.3).exp()
        pg = torch.max(-adv * ratio, -adv * ratio.clamp(0.8, 1.2)).mean()  # clipped samples: exact zeros
        v = model.values(frames).pow(2).mean(dim=1).sum()
        loss = pg - 0.0 * beta_entropy(conc).mean() + 0.5 * v if with_entropy else pg + 0.5 * v
        loss.backward()
        grads.append(_grads(model))
    assert all(torch.equal(g, h) for g, h in zip(*grads, strict=True))


def test_clip_grad_norm_is_torchs() -> None:
    for max_norm in (0.5, 1e3):  # clipping and not clipping
        a, b = make(), make()
        frames = torch.randn(16, 1, 5)
        for model in (a, b):
            (model.values(frames).sum() + model.concentration(frames).sum()).mul(100.0).backward()
        torch.nn.utils.clip_grad_norm_(list(a.parameters()), max_norm)
        _clip_grad_norm(list(b.parameters()), max_norm)
        assert all(torch.equal(g, h) for g, h in zip(_grads(a), _grads(b), strict=True))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
                and all(_same(x, y) for x, y in zip(a.tolist(), b.tolist(), strict=True)))
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def test_one_env_vector_steps_as_gymnasiums_sync_vector_env(countdown: Any) -> None:
    mode = gym.vector.AutoresetMode.SAME_STEP
    ref = gym.vector.SyncVectorEnv([lambda: countdown(3, "terminate")], autoreset_mode=mode)
    ours = OneEnvVector([lambda: countdown(3, "terminate")], autoreset_mode=mode)
    assert _same(ref.reset(seed=[7]), ours.reset(seed=[7]))
    actions = np.random.default_rng(0).uniform([-1.0, 0.0], [1.0, 2.0], (40, 1, 2)).astype(np.float32)
    ended = 0
    for action in actions:  # every third step ends an episode: final_obs / final_info and the autoreset
        a, b = ref.step(action), ours.step(action)
        assert len(a) == len(b) == 5 and all(_same(x, y) for x, y in zip(a, b, strict=True))
        ended += int(a[2][0])
    assert ended == 13
