"""Actor (Beta policy) and N critics over a window of the last J observation frames.

Input layout, the contract with the caller: every network takes ``frames`` of shape
``[B, J, obs_dim]``, the last J observations of one env, oldest first. Conditioning inputs
(the hint's 4-dim scenario vector, 9-dim object vector and the critic weights lambda) are
*part of the observation*: the caller appends them to each raw observation before frame
stacking (``obs = concat(raw, scenario, object, lambda)``), so the actor and every critic see
them in every frame with no second input path, and ``obs_dim`` counts them.

Each trunk is a per-frame MLP followed by a GRU over the J frames (the paper's spatial encoder +
GRU). The GRU starts from zero on every window, so no hidden state is carried between env steps
and rollout samples can be shuffled freely (no truncated BPTT bookkeeping). ``gru_size=0`` drops
the GRU and runs the MLP on the J frames concatenated, which with J=1 is SB3's ``MlpPolicy``.

Actor and critics have separate trunks (the paper's "independent representation learning for
distinct objectives"), so the N critics never share features with each other or with the actor.

With ``normalize_obs`` every network sees each observation entry standardised by a running mean and
variance (SB3's ``VecNormalize(norm_obs=True)``, clipped to +-10), kept in the model as buffers so a
loaded checkpoint normalises exactly as in training; the learner updates them once per rollout
(``ObservationNormalizer.update``). A constant entry (a hint feature that never changes in a
condition) then reads 0 whatever its value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch
from torch import nn
from torch.distributions import Beta
from torch.nn import functional as F

from hcrmp_data.errors import ConfigError
from hcrmp_data.rl.moments import merge_moments


@dataclass(frozen=True)
class NetworkConfig:
    """Shape of the actor and critic networks."""

    frames: int = 1  # J: observation frames the networks see (J=1: the current observation only)
    hidden_sizes: tuple[int, ...] = (64, 64)  # per-frame MLP widths, for the actor and each critic
    gru_size: int = 64  # GRU hidden size over the J frames; 0 = no GRU, MLP over concatenated frames
    activation: Literal["tanh", "relu"] = "tanh"  # hidden-layer nonlinearity
    ortho_init: bool = True  # orthogonal init (gains sqrt 2 / 0.01 policy head / 1 value head), as SB3
    beta_eps: float = 1e-6  # Beta samples are clamped to [eps, 1-eps] so log-probs stay finite
    # alpha = beta of the starting policy (the head's bias); None: softplus(0) + 1 = 1.69, an action std of
    # ~0.5 on [-1, 1]. 8 gives ~0.24: the spread that exploration on the road needs (docs/rl.md).
    init_concentration: float | None = None
    normalize_obs: bool = False  # standardise each observation entry by running statistics (ObservationNormalizer)

    def __post_init__(self) -> None:
        if self.frames < 1:
            raise ConfigError(f"network.frames: must be >= 1, got {self.frames}")
        if not self.hidden_sizes or any(h < 1 for h in self.hidden_sizes):
            raise ConfigError(f"network.hidden_sizes: need one or more sizes >= 1, got {self.hidden_sizes}")
        if self.gru_size < 0:
            raise ConfigError(f"network.gru_size: must be >= 0 (0 = no GRU), got {self.gru_size}")
        if self.activation not in ("tanh", "relu"):
            raise ConfigError(f"network.activation: {self.activation!r} is not one of 'tanh', 'relu'")
        if not 0.0 < self.beta_eps < 0.01:
            raise ConfigError(f"network.beta_eps: must lie in (0, 0.01), got {self.beta_eps}")
        if self.init_concentration is not None and not self.init_concentration > 1.0:
            raise ConfigError(f"network.init_concentration: must be > 1 (or null), got {self.init_concentration}")
        object.__setattr__(self, "hidden_sizes", tuple(self.hidden_sizes))


def _init(layer: nn.Linear, gain: float, ortho: bool) -> nn.Linear:
    if ortho:
        nn.init.orthogonal_(layer.weight, gain)
        nn.init.zeros_(layer.bias)
    return layer


class ObservationNormalizer(nn.Module):
    """``(obs - mean) / sqrt(var + eps)``, clipped to +-``clip``, with running per-entry statistics.

    The statistics start at mean 0, variance 1 (a count of ``1e-4``, as SB3's ``RunningMeanStd``) and
    merge each batch by the parallel-variance rule, in float64; the forward pass rounds them to float32.
    """

    eps = 1e-8
    clip = 10.0

    def __init__(self, obs_dim: int) -> None:
        super().__init__()
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(obs_dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(obs_dim, dtype=torch.float64))

    def update(self, obs: torch.Tensor) -> None:
        """Merge a batch of observations ``[..., obs_dim]`` into the running statistics."""
        batch = obs.reshape(-1, self.mean.numel()).double()
        n = batch.shape[0]
        if n == 0:
            return
        merged = merge_moments(self.mean, self.var, self.count, batch.mean(0), batch.var(0, unbiased=False), n)
        for buffer, value in zip((self.mean, self.var, self.count), merged, strict=True):
            buffer.copy_(value)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        shift, scale = self.mean.float(), (self.var + self.eps).rsqrt().float()
        return ((frames - shift) * scale).clamp(-self.clip, self.clip)


class FrameEncoder(nn.Module):
    """``[B, J, obs_dim] -> [B, out_dim]``: per-frame MLP then GRU, or an MLP over the flat window."""

    def __init__(self, obs_dim: int, cfg: NetworkConfig) -> None:
        super().__init__()
        act: type[nn.Module] = nn.Tanh if cfg.activation == "tanh" else nn.ReLU
        in_dim = obs_dim if cfg.gru_size else obs_dim * cfg.frames
        layers: list[nn.Module] = []
        for width in cfg.hidden_sizes:
            layers += [_init(nn.Linear(in_dim, width), math.sqrt(2), cfg.ortho_init), act()]
            in_dim = width
        self.mlp = nn.Sequential(*layers)
        self.gru = nn.GRU(in_dim, cfg.gru_size, batch_first=True) if cfg.gru_size else None
        self.out_dim = cfg.gru_size or in_dim

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        if self.gru is None:
            return self.mlp(frames.flatten(1))
        _, h_last = self.gru(self.mlp(frames))  # h_last: [1, B, gru_size]
        return h_last[0]


class ActorCritic(nn.Module):
    """Beta policy over a bounded box and ``n_critics`` value heads, each with its own trunk.

    The policy is a product of independent Beta(alpha, beta) over ``x`` in [0, 1]^act_dim with
    ``alpha, beta = softplus(.) + 1`` (so both >= 1: unimodal, finite density at the bounds). The
    env action is ``low + (high - low) * x``. Log-probabilities and entropy are of ``x``: the affine
    map adds a constant that cancels in the PPO ratio.
    """

    def __init__(
        self,
        obs_dim: int,
        act_low: torch.Tensor,
        act_high: torch.Tensor,
        n_critics: int,
        cfg: NetworkConfig,
    ) -> None:
        super().__init__()
        if n_critics < 1:
            raise ValueError(f"n_critics must be >= 1, got {n_critics}")
        self.cfg = cfg
        self.obs_dim = obs_dim
        self.act_dim = int(act_low.numel())
        self.register_buffer("act_low", act_low.detach().clone().float())
        self.register_buffer("act_scale", (act_high - act_low).detach().clone().float())
        self.obs_norm = ObservationNormalizer(obs_dim) if cfg.normalize_obs else None
        self.actor_trunk = FrameEncoder(obs_dim, cfg)
        self.actor_head = _init(nn.Linear(self.actor_trunk.out_dim, 2 * self.act_dim), 0.01, cfg.ortho_init)
        if cfg.init_concentration is not None:  # softplus(b) + 1 = c  <=>  b = log(exp(c - 1) - 1)
            with torch.no_grad():
                self.actor_head.bias.fill_(math.log(math.expm1(cfg.init_concentration - 1.0)))
        self.critic_trunks = nn.ModuleList(FrameEncoder(obs_dim, cfg) for _ in range(n_critics))
        self.critic_heads = nn.ModuleList(
            _init(nn.Linear(t.out_dim, 1), 1.0, cfg.ortho_init) for t in self.critic_trunks
        )

    @property
    def n_critics(self) -> int:
        return len(self.critic_heads)

    def normalized(self, frames: torch.Tensor) -> torch.Tensor:
        """What the trunks read: ``frames`` standardised by the running statistics, or as they are."""
        return frames if self.obs_norm is None else self.obs_norm(frames)

    def _alpha_beta(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return F.softplus(self.actor_head(self.actor_trunk(self.normalized(frames)))).add(1.0).chunk(2, dim=-1)

    def distribution(self, frames: torch.Tensor) -> Beta:
        """The policy over ``x`` in [0, 1]^act_dim for a batch of frame windows ``[B, J, obs_dim]``."""
        return Beta(*self._alpha_beta(frames), validate_args=False)

    @staticmethod
    def beta(concentration: torch.Tensor) -> Beta:
        """The Beta of stacked ``(alpha, beta)`` pairs ``[..., A, 2]``, as ``draw`` returns them."""
        return Beta(concentration[..., 0], concentration[..., 1], validate_args=False)

    def concentration(self, frames: torch.Tensor) -> torch.Tensor:
        """The Beta parameters stacked ``[B, A, 2]`` = (alpha, beta), as collection stores them."""
        return torch.stack(self._alpha_beta(frames), -1)

    def act(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A clamped sample ``x`` and its joint log-density, ``([B, A], [B])``."""
        x, conc = self.draw(frames)
        return x, self.log_prob(self.beta(conc), x)

    def draw(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A clamped sample ``x`` and the ``(alpha, beta)`` it came from, ``([B, A], [B, A, 2])``.

        Collection stores the pair and scores the whole rollout at once afterwards (``log_prob`` is
        elementwise, so one call over ``[T, N, A]`` gives each step's bits); only the sampling runs per step.
        """
        alpha, beta = self._alpha_beta(frames)
        eps = self.cfg.beta_eps
        x = Beta(alpha, beta, validate_args=False).sample().clamp(eps, 1.0 - eps)
        return x, torch.stack((alpha, beta), -1)

    def values(self, frames: torch.Tensor) -> torch.Tensor:
        """Critic values ``[n_critics, B]``."""
        pairs = zip(self.critic_trunks, self.critic_heads, strict=True)
        inputs = self.normalized(frames)
        return torch.stack([head(trunk(inputs)).squeeze(-1) for trunk, head in pairs])

    def sample(self, frames: torch.Tensor) -> torch.Tensor:
        """A clamped Beta sample ``x`` in [eps, 1-eps]: store and score this value, not the raw draw."""
        return self.draw(frames)[0]

    def mean_action(self, frames: torch.Tensor) -> torch.Tensor:
        """Deterministic ``x``: the Beta mean alpha / (alpha + beta), for evaluation."""
        return self.distribution(frames).mean

    @staticmethod
    def log_prob(dist: Beta, x: torch.Tensor) -> torch.Tensor:
        """Joint log-density of ``x`` over action dimensions, ``[...]``."""
        return dist.log_prob(x).sum(-1)

    @staticmethod
    def entropy(dist: Beta) -> torch.Tensor:
        """Joint entropy over action dimensions, ``[...]``."""
        return dist.entropy().sum(-1)

    def to_env_action(self, x: torch.Tensor) -> torch.Tensor:
        """Map ``x`` in [0, 1]^act_dim onto the action box."""
        return self.act_low + self.act_scale * x


