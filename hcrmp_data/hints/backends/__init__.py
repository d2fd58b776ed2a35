"""LLM backends: ``surrogate`` (offline, deterministic) and ``openai`` (any chat-completions server).

Both take ``Request`` objects and return one ``Reply`` per request, in order; neither raises on a
bad model answer (parsing is ``hints.parse``'s job) and the openai one never raises on a failed call
either: it returns a reply with ``transport_error`` set.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from hcrmp_data.hints.conditions import Condition
from hcrmp_data.kb.priors import WeightPrior


@dataclass(frozen=True)
class Request:
    """One sampled response to ask for: a condition's prompt, its passages and the sample index."""

    prompt_hash: str
    sample: int
    seed: int  # derive_seed(run seed, "hint", prompt_hash, sample)
    prompt: str
    condition: Condition
    priors: Sequence[WeightPrior] = ()  # the retrieved passages' priors, best first (empty: no retrieval)


@dataclass(frozen=True)
class Reply:
    """What the backend answered, and what it cost."""

    text: str | None
    latency_ms: float
    prompt_tokens: int | None = None
    completion_tokens: int | None = None
    transport_error: str | None = None  # set when no reply came back (after retries)
    hallucinated: bool | None = None  # surrogate only: whether its hallucination model fired
    hallucination_kinds: tuple[str, ...] = field(default_factory=tuple)
