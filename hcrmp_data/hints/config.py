"""Configs of the hints stage and its backends (light: the CLI builds them before anything heavy loads)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

from hcrmp_data.errors import ConfigError

SURROGATE_MODEL = "surrogate-rules/1"  # bump when the surrogate's reasoner or hallucination model changes
HALLUCINATION_KINDS: tuple[str, ...] = (
    "wrong_scenario", "dropped_agent", "misplaced_agent", "skewed_weights", "inverted_weights",
)
PAPER_NON_HALLUCINATION = 0.5795


def _default_kinds() -> dict[str, float]:
    return {"wrong_scenario": 0.25, "dropped_agent": 0.2, "misplaced_agent": 0.2, "skewed_weights": 0.2,
            "inverted_weights": 0.15}


@dataclass(frozen=True)
class SurrogateConfig:
    """The surrogate's hallucination and latency models (``[hints.surrogate]``)."""

    rate: float = round(1.0 - PAPER_NON_HALLUCINATION, 4)  # P(a response has >= 1 hallucination)
    kinds: dict[str, float] = field(default_factory=_default_kinds)  # relative weight of each kind
    second_kind_prob: float = 0.2  # P(a second, different kind | hallucinating)
    latency_median_ms: float = 650.0  # median response time
    latency_sigma: float = 0.55  # log-sd of the lognormal response time
    stall_prob: float = 0.03  # P(a 2-6 s stall on top)

    def __post_init__(self) -> None:
        if not 0.0 <= self.rate <= 1.0:
            raise ConfigError(f"hints.surrogate.rate: {self.rate} is not a probability in [0, 1]")
        unknown = sorted(set(self.kinds) - set(HALLUCINATION_KINDS))
        if unknown:
            raise ConfigError(f"hints.surrogate.kinds: unknown kind {unknown[0]!r}; kinds are "
                              f"{', '.join(HALLUCINATION_KINDS)}")
        if any(w < 0 for w in self.kinds.values()) or sum(self.kinds.values()) <= 0:
            raise ConfigError("hints.surrogate.kinds: weights must be >= 0 with a positive sum")
        for name in ("second_kind_prob", "stall_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"hints.surrogate.{name}: {getattr(self, name)} is not a probability")
        if self.latency_median_ms <= 0 or self.latency_sigma < 0:
            raise ConfigError("hints.surrogate: latency_median_ms must be > 0 and latency_sigma >= 0")


@dataclass(frozen=True)
class OpenAIConfig:
    """Connection settings of the openai backend (``[hints.openai]``, ``--base-url``, ``--model``)."""

    base_url: str = "http://127.0.0.1:8000/v1"  # server root up to /v1
    model: str = "gpt-4o-mini"  # model name the server knows
    timeout_s: float = 60.0  # per-attempt timeout
    max_retries: int = 4  # retries after the first attempt, on 429/5xx/timeouts
    backoff_s: float = 0.5  # first backoff; doubles per retry (Retry-After wins when larger)
    concurrency: int = 8  # requests in flight at most
    max_tokens: int = 400  # completion budget per response

    def __post_init__(self) -> None:
        if not self.base_url.startswith(("http://", "https://")):
            raise ConfigError(f"hints.openai.base_url (--base-url) {self.base_url!r}: expected http(s)://host[:port]/v1")
        if not self.model:
            raise ConfigError("hints.openai.model (--model): name the model the server serves")
        if self.timeout_s <= 0 or self.backoff_s < 0 or self.max_retries < 0:
            raise ConfigError("hints.openai: timeout_s must be > 0, backoff_s and max_retries >= 0")
        if self.concurrency < 1:
            raise ConfigError(f"hints.openai.concurrency: must be >= 1, got {self.concurrency}")


@dataclass(frozen=True)
class HintsConfig:
    """What ``gen-hints`` generates (also the ``[hints]`` section of a pipeline file)."""

    backend: Literal["surrogate", "openai"] = "surrogate"  # which LLM answers
    samples: int = 4  # K sampled responses per condition
    temperature: float = 0.7  # sampling temperature (> 0 so samples differ)
    seed: int = 0  # run seed of the per-sample seeds
    retrieval: bool = True  # put the top-k KB passages in the prompt and anchor to them (CSA)
    top_k: int = 3  # passages per prompt
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)  # surrogate backend models
    openai: OpenAIConfig = field(default_factory=OpenAIConfig)  # openai backend connection

    def __post_init__(self) -> None:
        if self.samples < 1:
            raise ConfigError(f"hints.samples (--samples): must be >= 1, got {self.samples}")
        if not 0.0 <= self.temperature <= 2.0:
            raise ConfigError(f"hints.temperature: {self.temperature} is outside [0, 2]")
        if self.top_k < 1:
            raise ConfigError(f"hints.top_k: must be >= 1, got {self.top_k}")
        if self.backend == "openai" and self.samples > 1 and self.temperature == 0.0:
            raise ConfigError(
                f"hints.temperature (--temperature) 0 with {self.samples} samples: a real LLM at temperature 0 "
                "repeats one answer; use a temperature > 0 (default 0.7) or --samples 1"
            )

    def identity(self) -> dict[str, Any]:
        """The config as it enters the artifact id: only the chosen backend's section, no concurrency."""
        data = dataclasses.asdict(self)
        if self.backend == "surrogate":
            data.pop("openai")
            data["model"] = SURROGATE_MODEL
        else:
            data.pop("surrogate")
            data["openai"].pop("concurrency")
        if not self.retrieval:
            data.pop("top_k")
        from hcrmp_data.hints.conditions import CONDITION_SCHEME
        from hcrmp_data.hints.prompts import TEMPLATE_VERSION

        data["template_version"] = TEMPLATE_VERSION
        data["condition_scheme"] = CONDITION_SCHEME
        return data


