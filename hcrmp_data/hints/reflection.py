"""llm-reward's reflection step (AutoReward-style): training statistics go back to the backend, which
answers how to re-weigh the reward components.

The prompt states the episode outcomes of the last training round and the mean weights in force; the
reply is one JSON object of multiplicative factors, ``{"safety": f, "efficiency": f, "comfort": f}``
with each f in [0.25, 4]. The hints backend answers it: ``openai`` sends it to the chat server,
``surrogate`` (offline, deterministic) answers with its rule (safety grows with the share of crashes and
off-road ends, efficiency with the share of timeouts and standing ends, ``rl.envs``). A reply that does
not parse falls back to that rule, and the status says so. Either way the prompt, the reply text and
the factors are recorded in the revised hints artifact's config.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass
from typing import Any

from hcrmp_data.hints.config import HintsConfig
from hcrmp_data.names import COMPONENTS
from hcrmp_data.seeding import derive_seed

FACTOR_RANGE = (0.25, 4.0)
RULE = "outcome-multiplicative/1"
RULE_RATE = 1.0  # surrogate: f_i = 1 + RULE_RATE * feedback_i
PROMPT_VERSION = "hcrmp-reflection/1"


@dataclass(frozen=True)
class Reflection:
    """One reflection round's exchange and the factors that were applied."""

    factors: dict[str, float]  # applied to every parsed hint's weights, then renormalised
    status: str  # "ok" (the backend's reply) or "invalid->rule" / "transport_error->rule"
    feedback: dict[str, float]  # the shares the rule reads (reported in both cases)
    prompt: str
    reply: str | None
    backend: str

    def to_dict(self) -> dict[str, Any]:
        return {"factors": self.factors, "status": self.status, "feedback": self.feedback, "backend": self.backend,
                "prompt_version": PROMPT_VERSION,
                "prompt_sha256": hashlib.sha256(self.prompt.encode()).hexdigest(), "reply": self.reply}


def feedback_shares(outcomes: dict[str, int]) -> dict[str, float]:
    """Safety: share of episodes that crashed or left the road; efficiency: share that timed out or stood."""
    n = max(sum(outcomes.values()), 1)
    return {"safety": (outcomes.get("collision", 0) + outcomes.get("off_road", 0)) / n,
            "efficiency": (outcomes.get("timeout", 0) + outcomes.get("stuck", 0)) / n, "comfort": 0.0}


def rule_factors(outcomes: dict[str, int]) -> dict[str, float]:
    """The surrogate's answer, and every fallback's."""
    return {c: 1.0 + RULE_RATE * g for c, g in feedback_shares(outcomes).items()}


def reflection_prompt(outcomes: dict[str, int], weights: dict[str, float], round_: int) -> str:
    """What the backend is asked after training round ``round_ - 1``."""
    total = sum(outcomes.values())
    lines = [f"Reward reflection, round {round_}. The planner trained with these mean reward weights: "
             + ", ".join(f"{c} {weights[c]:.3f}" for c in COMPONENTS) + ".",
             f"Its last {total} training episodes ended as: "
             + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())) + ".",
             "How should each weight change? Answer with one JSON object of multiplicative factors, each "
             f"between {FACTOR_RANGE[0]} and {FACTOR_RANGE[1]}: "
             '{"safety": <factor>, "efficiency": <factor>, "comfort": <factor>}.']
    return "\n".join(lines)


def parse_factors(text: str | None) -> dict[str, float] | None:
    """The factors of a reply (a JSON object, optionally fenced), or None when it is not a valid answer."""
    if not text:
        return None
    match = re.search(r"\{.*\}", text, flags=re.S)
    if match is None:
        return None
    try:
        data = json.loads(match.group(0))
    except json.JSONDecodeError:
        return None
    if not isinstance(data, dict):
        return None
    out = {}
    for c in COMPONENTS:
        value = data.get(c)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return None
        if not FACTOR_RANGE[0] <= value <= FACTOR_RANGE[1]:
            return None
        out[c] = float(value)
    return out


def backend_of(identity: dict[str, Any]) -> HintsConfig:
    """The backend settings of a hints artifact, from its recorded config (``HintsConfig.identity``)."""
    from hcrmp_data.hints.config import OpenAIConfig

    openai = identity.get("openai")
    return HintsConfig(backend=identity.get("backend", "surrogate"),
                       temperature=float(identity.get("temperature", 0.7)), seed=int(identity.get("seed", 0)),
                       **({"openai": OpenAIConfig(**openai)} if isinstance(openai, dict) else {}))


def reflect(config: HintsConfig, outcomes: dict[str, int], weights: dict[str, float], round_: int) -> Reflection:
    """Ask ``config``'s backend for the factors of one reflection round."""
    prompt = reflection_prompt(outcomes, weights, round_)
    feedback = feedback_shares(outcomes)
    if config.backend == "surrogate":
        factors = rule_factors(outcomes)
        return Reflection(factors, "ok", feedback, prompt, json.dumps(factors, sort_keys=True), "surrogate")
    from hcrmp_data.hints.backends.openai import OpenAIBackend

    reply = OpenAIBackend(config.openai, temperature=config.temperature).chat(
        prompt, seed=derive_seed(config.seed, "reflection", round_))
    factors = parse_factors(reply.text)
    if factors is None:
        status = "transport_error->rule" if reply.transport_error else "invalid->rule"
        return Reflection(rule_factors(outcomes), status, feedback, prompt, reply.text, "openai")
    return Reflection(factors, "ok", feedback, prompt, reply.text, "openai")
