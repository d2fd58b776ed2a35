"""What the learner batches or leaves out gives the bits of doing it step by step (training bytes are pinned)."""

from __future__ import annotations

import torch

from hcrmp_data.rl.networks import ActorCritic, NetworkConfig

LOW, HIGH = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 2.0])


def make(obs_dim: int = 5, n_critics: int = 2, **cfg: object) -> ActorCritic:
    torch.manual_seed(0)
    return ActorCritic(obs_dim, LOW, HIGH, n_critics, NetworkConfig(**cfg))  # type: ignore[arg-type]


def test_rollout_scored_at_once_equals_each_step_scored_alone() -> None:
    model = make(gru_size=8, frames=2)
    steps = []
    with torch.no_grad():
        torch.manual_seed(1)
        for _ in range(300):  # one env, one draw per step, as collection does
            steps.append(model.draw(torch.randn(1, 2, 5) * 3.0))
        x = torch.stack([s[0] for s in steps])  # [T, 1, A]
        conc = torch.stack([s[1] for s in steps])  # [T, 1, A, 2]
        batched = model.log_prob(model.beta(conc), x)
        for t, (x_t, conc_t) in enumerate(steps):
            dist = torch.distributions.Beta(conc_t[..., 0], conc_t[..., 1], validate_args=False)
            assert torch.equal(batched[t], dist.log_prob(x_t).sum(-1))
        torch.manual_seed(1)
        frames = torch.randn(1, 2, 5) * 3.0
        x_act, logp_act = model.act(frames)
        assert torch.equal(model.concentration(frames), steps[0][1])
    assert torch.equal(x_act, x[0]) and torch.equal(logp_act, batched[0])


def _grads(model: ActorCritic) -> list[torch.Tensor]:
    return [torch.zeros(0) if p.grad is None else p.grad.clone() for p in model.parameters()]


def test_leaving_a_zero_weighted_entropy_out_of_the_graph_changes_no_gradient() -> None:
    frames, x = torch.randn(64, 1, 5), torch.rand(64, 2).clamp(1e-6, 1 - 1e-6)
    adv = torch.randn(64)
    grads = []
    for with_entropy in (True, False):
        model = make()
        dist = model.distribution(frames)
        ratio = (model.log_prob(dist, x) - 0.3).exp()
        pg = torch.max(-adv * ratio, -adv * ratio.clamp(0.8, 1.2)).mean()  # clipped samples: exact zeros
        v = model.values(frames).pow(2).mean(dim=1).sum()
        loss = pg - 0.0 * model.entropy(dist).mean() + 0.5 * v if with_entropy else pg + 0.5 * v
        loss.backward()
        grads.append(_grads(model))
    assert all(torch.equal(g, h) for g, h in zip(*grads, strict=True))
