"""The prompt: one versioned template that renders a condition and its retrieved passages.

The template version is part of every prompt hash, so changing the wording (``TEMPLATE``) requires a
new ``TEMPLATE_VERSION``; hints generated with another template never answer this one's lookups.
The response schema is spelled out in the prompt, so any chat model (or the surrogate) can answer it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from hcrmp_data.hints.conditions import OBJECT_CATEGORIES, Condition, describe

TEMPLATE_VERSION = "hcrmp-prompt/1"
SCENARIO_LABELS: tuple[str, ...] = ("overtaking", "merging", "emergency_obstacle", "urban_pedestrian")
"""The 4 scenario-level classes the LLM chooses from (ASR's 4-dim scenario vector, in this order)."""
CRITICALITY_LABELS: tuple[str, ...] = ("low", "medium", "high")

SYSTEM = (
    "You are the semantic reasoning module of an autonomous-driving motion planner. You never control "
    "the car; you describe the situation and how much the planner's safety, efficiency and comfort critics "
    "should count. Answer with one JSON object and nothing else."
)

RESPONSE_SCHEMA = (
    "{\n"
    f'  "scenario_class": one of {"|".join(SCENARIO_LABELS)},\n'
    f'  "critical_agents": [ {{"direction": one of {"|".join(OBJECT_CATEGORIES)}, '
    f'"criticality": one of {"|".join(CRITICALITY_LABELS)}}} ],\n'
    '  "weights": {"safety": number in [0,1], "efficiency": number in [0,1], "comfort": number in [0,1]},\n'
    '  "rationale": short string\n'
    "}\n"
    "The three weights must sum to 1."
)

TEMPLATE = """Driving situation (perceived by the ego vehicle):
{situation}

{context}Tasks:
1. Classify the scenario.
2. List the critical agents around the ego by direction (front, front_left, left, rear_left, rear,
   rear_right, right, front_right; pedestrians as pedestrian) with their criticality.
3. Give the critic weights for this situation.

Respond with JSON of this form:
{schema}
"""


@dataclass(frozen=True)
class PassageRef:
    """A retrieved passage as the prompt shows it."""

    id: str
    text: str
    score: float


def render_context(passages: Sequence[PassageRef]) -> str:
    """The retrieved-rules block (empty without retrieval, i.e. the no-CSA ablation)."""
    if not passages:
        return ""
    lines = ["Relevant traffic rules and guidance (retrieved from the knowledge base):"]
    lines += [f"[{p.id}] {p.text}" for p in passages]
    return "\n".join(lines) + "\n\n"


def render_prompt(condition: Condition, passages: Sequence[PassageRef] = ()) -> str:
    """The user message for one condition; deterministic text for deterministic inputs."""
    return TEMPLATE.format(situation=describe(condition), context=render_context(passages), schema=RESPONSE_SCHEMA)


def messages(prompt: str) -> list[dict[str, str]]:
    """Chat-completions messages for a rendered prompt."""
    return [{"role": "system", "content": SYSTEM}, {"role": "user", "content": prompt}]
