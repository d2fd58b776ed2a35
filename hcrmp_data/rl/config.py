"""Configs of the train and eval stages (light: the CLI builds them before torch or SUMO load).

``TrainConfig.ppo`` and ``.scm`` hold *overrides* of the method's PPO defaults (``DEFAULT_PPO``)
and of the Semantic Cache's ``CacheConfig``; the stage resolves them into the full dataclasses,
whose every field enters the checkpoint's id, and rejects unknown keys naming them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hcrmp_data.errors import ConfigError
from hcrmp_data.names import DENSITY_CHOICES, SCENARIOS

# The shared PPO hyperparameters of every method on the SUMO envs (``--set ppo.KEY=VALUE`` overrides).
DEFAULT_PPO: dict[str, Any] = {
    "n_envs": 4,
    "n_steps": 256,
    "minibatch_size": 256,
    "n_epochs": 10,
    "gamma": 0.995,  # version 8: the end of a 30-50 s episode reaches the decisions (docs/rl.md)
    "gae_lambda": 0.95,
    "learning_rate": 3e-4,
    "anneal_lr": True,
    "normalize_reward": True,
    "ent_coef": 0.0,
    "clip_range": 0.2,
    "vector_env": "async",
    # steering noise correlated in time (rho 0.8), annealed to white over the first 3/4 of the updates
    # (rl.exploration; docs/rl.md, "Version 9: correlated steering noise, annealed, is the default")
    "action_noise_rho": [0.0, 0.8],
    "action_noise_anneal": 0.75,
    "network": {"frames": 4, "hidden_sizes": [64, 64], "gru_size": 64, "init_concentration": 8.0,
                "normalize_obs": True},
}


@dataclass(frozen=True)
class TrainConfig:
    """One ``hcrmp-data train`` run (``[train]`` of a pipeline file)."""

    method: str = "hcrmp"  # --method: a name of rl.methods.METHODS
    scenario: str = "overtaking"  # --scenario
    density: str = "medium"  # --density: low, medium, high or mixed (a uniform draw per episode)
    steps: int = 100_000  # --steps: env steps over all envs (rounded up to whole rollouts)
    seed: int = 0  # --seed: the run seed (training episode seeds, init, sampling, SCM draws)
    hint_period: int = 10  # control steps between hints (10 x 0.1 s = the paper's 1 s)
    max_agents: int = 10  # observation slots of the env
    demo_starts: float = 0.5  # share of training episodes that start where a scripted prefix left off (docs/rl.md)
    demo_horizon: float = 0.5  # the longest scripted prefix, as a share of the scenario's time limit
    stuck_limit: float = 0.0  # s: a training episode whose ego stands this long ends as a failure (rl.envs); 0: never
    timeout_penalty: float = 0.5  # share of the crash's penalty a training episode pays at the time limit (rl.envs)
    iterations: int = 0  # llm-reward reflection rounds: K revised hints versions, K + 1 trainings (docs/rl.md)
    semantic_embedder: str = "minilm"  # vlm-reward's text encoder (kb.embedders; "hash" is fast, for tests)
    ppo: dict[str, Any] = field(default_factory=dict)  # overrides of DEFAULT_PPO (e.g. n_envs, network.frames)
    scm: dict[str, Any] = field(default_factory=dict)  # overrides of hints.cache.CacheConfig

    def __post_init__(self) -> None:
        from hcrmp_data.rl.methods import get_method

        get_method(self.method)
        if self.scenario not in SCENARIOS:
            raise ConfigError(f"--scenario {self.scenario!r}: choose one of {', '.join(SCENARIOS)}")
        if self.density not in DENSITY_CHOICES:
            raise ConfigError(f"--density {self.density!r}: choose one of {', '.join(DENSITY_CHOICES)}")
        for name in ("steps", "hint_period", "max_agents"):
            if getattr(self, name) < 1:
                raise ConfigError(f"train.{name}: must be >= 1, got {getattr(self, name)}")
        if self.semantic_embedder not in ("minilm", "hash", "hybrid"):
            raise ConfigError(f"train.semantic_embedder {self.semantic_embedder!r}: choose minilm, hash or hybrid")
        if not isinstance(self.demo_starts, (int, float)) or not 0.0 <= self.demo_starts <= 1.0:
            raise ConfigError(f"train.demo_starts: must be a share in [0, 1] (0: no prefix), got {self.demo_starts!r}")
        if not isinstance(self.demo_horizon, (int, float)) or not 0.0 < self.demo_horizon <= 1.0:
            raise ConfigError(f"train.demo_horizon: must be a share in (0, 1] of the time limit, got "
                              f"{self.demo_horizon!r}; to train without prefixes set demo_starts = 0")
        if not isinstance(self.stuck_limit, (int, float)) or not self.stuck_limit >= 0.0:
            raise ConfigError(f"train.stuck_limit: must be seconds >= 0 (0: never end a standing episode), got "
                              f"{self.stuck_limit!r}")
        if not isinstance(self.timeout_penalty, (int, float)) or not 0.0 <= self.timeout_penalty <= 1.0:
            raise ConfigError(f"train.timeout_penalty: must be a share in [0, 1] of the crash's penalty (0: none), got "
                              f"{self.timeout_penalty!r}")
        if self.iterations < 0:
            raise ConfigError(f"--iterations: must be >= 0, got {self.iterations}")
        for key in ("seed", "total_steps", "reward_components", "critic_weights"):
            if key in self.ppo:
                raise ConfigError(f"train.ppo.{key}: set by the run (--seed, --steps, --method), not by ppo overrides")


@dataclass(frozen=True)
class EvalConfig:
    """One ``hcrmp-data eval`` run (``[eval]`` of a pipeline file)."""

    episodes: int = 20  # --episodes per checkpoint, on the fixed evaluation seeds
    scenario: str | None = None  # --scenario; None: the checkpoints' training scenario
    density: str | None = None  # --density; None: the checkpoints' training density
    bootstrap: int = 2000  # bootstrap resamples of the confidence intervals
    confidence: float = 0.95  # CI level

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ConfigError(f"--episodes: must be >= 1, got {self.episodes}")
        if self.scenario is not None and self.scenario not in SCENARIOS:
            raise ConfigError(f"--scenario {self.scenario!r}: choose one of {', '.join(SCENARIOS)}")
        if self.density is not None and self.density not in DENSITY_CHOICES:
            raise ConfigError(f"--density {self.density!r}: choose one of {', '.join(DENSITY_CHOICES)}")
        if self.bootstrap < 100:
            raise ConfigError(f"eval.bootstrap: use at least 100 resamples, got {self.bootstrap}")
        if not 0.5 <= self.confidence < 1.0:
            raise ConfigError(f"eval.confidence: must lie in [0.5, 1), got {self.confidence}")
