"""The rollout stage's config (light: the CLI builds it before anything heavy is imported)."""

from __future__ import annotations

from dataclasses import dataclass

from hcrmp_data.errors import ConfigError
from hcrmp_data.names import DENSITIES, SCENARIOS

POLICIES = ("scripted", "random")


@dataclass(frozen=True)
class RolloutConfig:
    """What ``rollout`` runs (also the ``[rollout]`` section of a pipeline file)."""

    scenario: str = "overtaking"  # driving condition (hcrmp_data.names.SCENARIOS)
    density: str = "medium"  # traffic density: low, medium, high
    episodes: int = 10  # number of episodes
    seed: int = 0  # run seed; episode seeds are derive_seed(seed, "rollout", episode)
    policy: str = "scripted"  # scripted, random, or a checkpoint directory / checkpoint artifact id
    hint_period: int = 10  # control steps between two conditions (10 x 0.1 s = the paper's 1 s hint period)
    workers: int = 2  # worker processes, one SUMO simulation each (not part of the artifact id)

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ConfigError(f"rollout.scenario (--scenario) {self.scenario!r}: choose one of {', '.join(SCENARIOS)}")
        if self.density not in DENSITIES:
            raise ConfigError(f"rollout.density (--density) {self.density!r}: choose one of {', '.join(DENSITIES)}")
        if self.episodes < 1:
            raise ConfigError(f"rollout.episodes (--episodes): must be >= 1, got {self.episodes}")
        if self.hint_period < 1:
            raise ConfigError(f"rollout.hint_period: must be >= 1 control step, got {self.hint_period}")
        if self.workers < 1:
            raise ConfigError(f"rollout.workers (--workers): must be >= 1, got {self.workers}")
        if not self.policy:
            raise ConfigError("rollout.policy (--policy): give scripted, random or a checkpoint")
