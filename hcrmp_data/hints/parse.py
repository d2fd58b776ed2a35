"""Robust parsing of an LLM's reply into a hint; every way a reply can be malformed has a status.

Never raises on model output: a reply that is not JSON, misses a field, names an unknown class or
direction, has weights that are NaN, out of [0, 1] or do not sum to one (within ``SUM_TOLERANCE``),
gets its status and no hint. ``STATUSES`` lists every status, so run summaries count each kind.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from typing import Any

from hcrmp_data.hints.conditions import OBJECT_CATEGORIES
from hcrmp_data.hints.prompts import CRITICALITY_LABELS, SCENARIO_LABELS
from hcrmp_data.names import COMPONENTS

SUM_TOLERANCE = 0.011  # 0.33 + 0.33 + 0.33 passes; parsed weights are then renormalised to sum one
STATUSES: tuple[str, ...] = (
    "ok",
    "empty",  # no text at all
    "not_json",  # no JSON object could be decoded
    "not_object",  # JSON, but not an object
    "missing_field",  # scenario_class, critical_agents or weights absent
    "bad_scenario",  # scenario_class not one of SCENARIO_LABELS
    "bad_agents",  # critical_agents not a list of {direction, criticality} with known values
    "bad_weights",  # weights not an object of three numbers
    "nan_weights",  # a weight is NaN or infinite
    "weights_range",  # a weight outside [0, 1]
    "weights_sum",  # weights do not sum to one
    "transport_error",  # the backend got no reply (timeout, HTTP error after retries)
)
_FENCE = re.compile(r"```(?:json)?\s*(.*?)```", re.DOTALL)


@dataclass(frozen=True)
class Parsed:
    """The parse of one reply: ``status`` and, when it is ``ok``, the hint's fields."""

    status: str
    detail: str = ""
    scenario_class: str | None = None
    agents: tuple[tuple[str, str], ...] = ()
    weights: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _decode(text: str) -> Any:
    """The first JSON value in ``text``: whole text, a fenced block, or the outermost braces."""
    candidates = [text.strip()]
    candidates += [m.strip() for m in _FENCE.findall(text)]
    start, end = text.find("{"), text.rfind("}")
    if 0 <= start < end:
        candidates.append(text[start : end + 1])
    for candidate in candidates:
        try:
            return json.loads(candidate)
        except (json.JSONDecodeError, ValueError, RecursionError):
            continue
    raise ValueError("no JSON object found")


def parse_response(text: str | None) -> Parsed:
    """Parse one reply; see ``STATUSES`` for the failure kinds."""
    if text is None or not text.strip():
        return Parsed("empty")
    try:
        obj = _decode(text)
    except ValueError as exc:
        return Parsed("not_json", str(exc))
    if not isinstance(obj, dict):
        return Parsed("not_object", type(obj).__name__)
    for name in ("scenario_class", "critical_agents", "weights"):
        if name not in obj:
            return Parsed("missing_field", name)
    scenario = obj["scenario_class"]
    if not isinstance(scenario, str) or scenario.strip().lower() not in SCENARIO_LABELS:
        return Parsed("bad_scenario", repr(scenario)[:80])
    agents_raw = obj["critical_agents"]
    if not isinstance(agents_raw, list):
        return Parsed("bad_agents", "critical_agents is not a list")
    agents = []
    for item in agents_raw:
        if not isinstance(item, dict):
            return Parsed("bad_agents", "an agent is not an object")
        direction, level = item.get("direction"), item.get("criticality")
        if not isinstance(direction, str) or direction.strip().lower() not in OBJECT_CATEGORIES:
            return Parsed("bad_agents", f"direction {direction!r}"[:80])
        if not isinstance(level, str) or level.strip().lower() not in CRITICALITY_LABELS:
            return Parsed("bad_agents", f"criticality {level!r}"[:80])
        agents.append((direction.strip().lower(), level.strip().lower()))
    weights_raw = obj["weights"]
    if not isinstance(weights_raw, dict) or any(a not in weights_raw for a in COMPONENTS):
        return Parsed("bad_weights", "weights must hold safety, efficiency and comfort")
    weights = {}
    for a in COMPONENTS:
        value = weights_raw[a]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            if isinstance(value, str) and value.strip().lower() in ("nan", "inf", "-inf", "infinity"):
                return Parsed("nan_weights", f"{a}={value!r}")
            return Parsed("bad_weights", f"{a}={value!r}"[:80])
        if not math.isfinite(value):
            return Parsed("nan_weights", f"{a}={value!r}")
        weights[a] = float(value)
    if any(not 0.0 <= w <= 1.0 for w in weights.values()):
        return Parsed("weights_range", json.dumps(weights))
    total = sum(weights.values())
    if abs(total - 1.0) > SUM_TOLERANCE:
        return Parsed("weights_sum", f"sum {total:.4f}")
    weights = {a: w / total for a, w in weights.items()}
    return Parsed("ok", "", scenario.strip().lower(), tuple(agents), weights)
