"""Driving *conditions*: the ego's perception at a hint period, binned onto a finite, documented grid.

A condition is what the LLM is asked about, and what identifies a hint. Every field is an integer
bin (or an enum index), so the set of possible conditions is finite (``GRID_SIZE``) and the same
perception always gives the same canonical bytes and prompt hash. It is computed from the vector
observation only (``condition_from_obs``), so a training or evaluation run computes exactly the
conditions a rollout recorded, with no access to simulator internals.

Fields (see docs/hints.md for the thresholds):

    scenario     topology class: 0 multi-lane road with a slow leader (overtaking), 1 on-ramp merge,
                 2 three-lane road with a blocked lane (trilemma), 3 urban street with curb parking
    density      0 low, 1 medium, 2 high
    speed_limit  0 <= 15 m/s (urban), 1 <= 23 m/s, 2 above
    ego_speed    ego speed / limit: 0 < .25, 1 < .5, 2 < .75, 3 < .95, 4 above
    lane_end     0 the lane does not end within 200 m, 1 ends within 200 m, 2 within 60 m
    lane_pos     0 only lane, 1 rightmost, 2 middle, 3 leftmost
    parked       static agents off the ego lane ahead within 50 m (parked cars): 0, 1, 2 = two or more
    obj_<c>      for each of the 9 object categories (``OBJECT_CATEGORIES``) the threat of its most
                 critical visible agent: 0 none, 1 present, 2 near (TTC < 6 s or gap < 15 m),
                 3 critical (TTC < 2.5 s or gap < 5 m; a pedestrian within 30 m ahead near the path)
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hcrmp_data.config import canonical_json, unknown_and_missing
from hcrmp_data.errors import HcrmpError
from hcrmp_data.names import DENSITIES, SCENARIOS

OBJECT_CATEGORIES: tuple[str, ...] = (
    "front", "front_left", "left", "rear_left", "rear", "rear_right", "right", "front_right", "pedestrian",
)
"""The 9 object-level categories: 8 lane-relative directions around the ego, then pedestrians anywhere."""

THREAT_LEVELS = 4  # none, present, near, critical
CONTEXT_FIELDS: tuple[tuple[str, int], ...] = (
    ("scenario", len(SCENARIOS)),
    ("density", len(DENSITIES)),
    ("speed_limit", 3),
    ("ego_speed", 5),
    ("lane_end", 3),
    ("lane_pos", 4),
    ("parked", 3),
)
FIELDS: tuple[tuple[str, int], ...] = CONTEXT_FIELDS + tuple((f"obj_{c}", THREAT_LEVELS) for c in OBJECT_CATEGORIES)
"""Every condition field and its number of bins, in the order of the packed integer key."""

FIELD_NAMES: tuple[str, ...] = tuple(name for name, _ in FIELDS)
GRID_SIZE: int = math.prod(n for _, n in FIELDS)
"""Number of possible conditions: 4*3*3*5*3*4*3 * 4**9 = 1,698,693,120 (most are unreachable)."""

CONDITION_SCHEME = "hcrmp-condition/1"  # bump when a field or a threshold changes
SIDE_ZONE = 4.0  # m: |dx| below this (centre to centre) counts as beside the ego
PARKED_RANGE = 50.0  # m ahead
_N_HEAD = 14  # ego (6) + road (6) + nav (2) entries of the observation vector
_AGENT_FEATURES = 9
_AGENT_SCALE = np.array([1.0, 50.0, 10.0, 20.0, 5.0, 2.0, 10.0, 1.0, 1.0])
EGO_LENGTH = 4.5


class ConditionError(HcrmpError):
    """A condition field is missing, unknown or out of its bins."""


@dataclass(frozen=True)
class Condition:
    """One cell of the condition grid: integer bins for every field of ``FIELDS``."""

    bins: tuple[int, ...]

    def __post_init__(self) -> None:
        if len(self.bins) != len(FIELDS):
            raise ConditionError(f"a condition has {len(FIELDS)} fields, got {len(self.bins)}")
        for (name, n), value in zip(FIELDS, self.bins, strict=True):
            if not 0 <= int(value) < n:
                raise ConditionError(f"condition field {name!r}={value} is outside its bins 0..{n - 1}")

    @classmethod
    def from_fields(cls, fields: Mapping[str, int]) -> Condition:
        """Build from ``{field: bin}``; every field is required and unknown ones are errors."""
        unknown, missing = unknown_and_missing(fields, FIELD_NAMES)
        if unknown:
            raise ConditionError(f"unknown condition field {unknown!r}; fields are {', '.join(FIELD_NAMES)}")
        if missing:
            raise ConditionError(f"condition field {missing!r} is missing")
        return cls(tuple(int(fields[n]) for n in FIELD_NAMES))

    @classmethod
    def from_key(cls, key: int) -> Condition:
        """Unpack the mixed-radix integer key (the inverse of ``key``)."""
        if not 0 <= int(key) < GRID_SIZE:
            raise ConditionError(f"condition key {key} is outside 0..{GRID_SIZE - 1}")
        bins = []
        rest = int(key)
        for _, n in reversed(FIELDS):
            bins.append(rest % n)
            rest //= n
        return cls(tuple(reversed(bins)))

    @classmethod
    def from_json(cls, text: str) -> Condition:
        """Parse the canonical JSON written in ``conditions`` and ``hints`` tables."""
        import json

        return cls.from_fields(json.loads(text))

    @property
    def fields(self) -> dict[str, int]:
        return dict(zip(FIELD_NAMES, self.bins, strict=True))

    def __getitem__(self, name: str) -> int:
        return self.bins[FIELD_NAMES.index(name)]

    @property
    def key(self) -> int:
        """Mixed-radix integer in [0, GRID_SIZE): a compact, sortable id of the grid cell."""
        out = 0
        for (_, n), value in zip(FIELDS, self.bins, strict=True):
            out = out * n + int(value)
        return out

    @property
    def scenario(self) -> str:
        return SCENARIOS[self["scenario"]]

    @property
    def density(self) -> str:
        return DENSITIES[self["density"]]

    @property
    def threats(self) -> tuple[int, ...]:
        """Threat level of each object category, in ``OBJECT_CATEGORIES`` order."""
        return self.bins[len(CONTEXT_FIELDS):]

    def canonical_json(self) -> str:
        """Sorted keys, integer bins: the bytes that identify the condition."""
        return canonical_json(self.fields)

    def canonical_bytes(self) -> bytes:
        return self.canonical_json().encode()

    def prompt_hash(self, template_version: str) -> str:
        """The id of (condition, prompt template): what a hint is looked up by."""
        return prompt_hash(self, template_version)


def prompt_hash(condition: Condition, template_version: str) -> str:
    """sha256 over the template version and the condition's canonical bytes, 16 hex digits."""
    digest = hashlib.sha256(f"{template_version}\n".encode() + condition.canonical_bytes()).hexdigest()
    return digest[:16]


def _bin(value: float, edges: Sequence[float]) -> int:
    """Index of the first edge above ``value`` (len(edges) when none is)."""
    for i, edge in enumerate(edges):
        if value < edge:
            return i
    return len(edges)


def _threat(gap: float, closing: float) -> int:
    ttc = gap / closing if closing > 0.1 else math.inf
    if gap < 5.0 or ttc < 2.5:
        return 3
    if gap < 15.0 or ttc < 6.0:
        return 2
    return 1


def _category(dx: float, dlane: float) -> int:
    if dlane >= 1:
        lateral = "left"
    elif dlane <= -1:
        lateral = "right"
    else:
        lateral = ""
    if lateral and abs(dx) <= SIDE_ZONE:
        return OBJECT_CATEGORIES.index(lateral)
    zone = "front" if dx > 0 else "rear"
    return OBJECT_CATEGORIES.index(f"{zone}_{lateral}" if lateral else zone)


def condition_from_obs(obs: np.ndarray, scenario: str, density: str, max_agents: int = 10) -> Condition:
    """The condition the ego perceives in a vector observation (see ``sim.observation`` for its layout).

    Only visible agents count (the observation holds no others), so an occluded pedestrian is not
    part of the condition until the line of sight clears, as for a real perception stack.
    """
    if scenario not in SCENARIOS:
        raise ConditionError(f"unknown scenario {scenario!r}; choose one of {', '.join(SCENARIOS)}")
    if density not in DENSITIES:
        raise ConditionError(f"unknown density {density!r}; choose one of {', '.join(DENSITIES)}")
    o = np.asarray(obs["vector"] if isinstance(obs, dict) else obs, dtype=np.float64)
    if o.shape != (_N_HEAD + _AGENT_FEATURES * max_agents,):
        raise ConditionError(
            f"observation has {o.shape} entries, expected {_N_HEAD + _AGENT_FEATURES * max_agents} "
            f"(vector layout with max_agents={max_agents})"
        )
    speed = o[0] * 30.0
    limit = o[5] * 30.0
    lane_index = round(o[9] * 3.0)
    num_lanes = round(o[10] * 3.0)
    lane_end_m = o[11] * 200.0
    if num_lanes <= 1:
        lane_pos = 0
    elif lane_index <= 0:
        lane_pos = 1
    elif lane_index >= num_lanes - 1:
        lane_pos = 3
    else:
        lane_pos = 2
    lane_end = 0 if lane_end_m >= 199.0 else (2 if lane_end_m < 60.0 else 1)
    threats = [0] * len(OBJECT_CATEGORIES)
    parked = 0
    agents = o[_N_HEAD:].reshape(max_agents, _AGENT_FEATURES) * _AGENT_SCALE
    for present, dx, dy, dvx, _dvy, dlane, length, is_ped, is_static in agents:
        if present < 0.5:
            continue
        gap = max(abs(dx) - 0.5 * length - 0.5 * EGO_LENGTH, 0.0)
        if is_ped > 0.5:
            level = 3 if (0.0 < dx < 30.0 and abs(dy) < 4.0) else (2 if abs(dx) < 30.0 else 1)
            idx = OBJECT_CATEGORIES.index("pedestrian")
        else:
            if is_static > 0.5 and dlane != 0 and 0.0 < dx < PARKED_RANGE:
                parked += 1
            closing = -dvx if dx > 0 else dvx
            idx = _category(dx, dlane)
            side = OBJECT_CATEGORIES[idx] in ("left", "right")
            level = 3 if side and gap < 1.0 else _threat(gap, closing)
        threats[idx] = max(threats[idx], level)
    fields = {
        "scenario": SCENARIOS.index(scenario),
        "density": DENSITIES.index(density),
        "speed_limit": _bin(limit, (15.01, 23.01)),
        "ego_speed": _bin(speed / max(limit, 1.0), (0.25, 0.5, 0.75, 0.95)),
        "lane_end": lane_end,
        "lane_pos": lane_pos,
        "parked": min(parked, 2),
        **{f"obj_{c}": t for c, t in zip(OBJECT_CATEGORIES, threats, strict=True)},
    }
    return Condition.from_fields(fields)


# The structured vector the Semantic Cache searches: every bin scaled to [0, 1] and weighted, scenario
# one-hot. Weights say how much a one-bin difference matters. The scenario class dominates: two
# conditions of different scenarios are >= 3 * sqrt(2) = 4.24 apart, two of one scenario <= 3.57
# (sqrt of the sum of the other weights squared), which lets the bank partition by scenario exactly.
VECTOR_DIM = len(SCENARIOS) + len(FIELDS) - 1
_VECTOR_WEIGHTS = {"scenario": 3.0, "density": 1.0, "speed_limit": 0.5, "ego_speed": 1.0, "lane_end": 1.0,
                   "lane_pos": 0.5, "parked": 0.5}
_OBJECT_WEIGHT = 1.0


def condition_vector(condition: Condition) -> np.ndarray:
    """float32 [VECTOR_DIM]: scenario one-hot, then each other field's bin / (bins - 1), weighted."""
    return condition_vectors([condition])[0]


def condition_vectors(conditions: Sequence[Condition]) -> np.ndarray:
    """float32 [N, VECTOR_DIM] for many conditions (see ``condition_vector``)."""
    bins = np.array([c.bins for c in conditions], dtype=np.float64).reshape(-1, len(FIELDS))
    return vectors_from_bins(bins)


def vectors_from_bins(bins: np.ndarray) -> np.ndarray:
    """The SCM vectors of an [N, len(FIELDS)] integer bin matrix (benchmarks build these directly)."""
    bins = np.asarray(bins, dtype=np.float64)
    n = len(bins)
    out = np.zeros((n, VECTOR_DIM), dtype=np.float32)
    scen = bins[:, 0].astype(np.int64)
    out[np.arange(n), scen] = _VECTOR_WEIGHTS["scenario"]
    for j, (name, size) in enumerate(FIELDS[1:], start=1):
        weight = _VECTOR_WEIGHTS.get(name, _OBJECT_WEIGHT)
        out[:, len(SCENARIOS) + j - 1] = weight * bins[:, j] / (size - 1)
    return out


def describe(condition: Condition) -> str:
    """A one-paragraph English description: the KB retrieval query and the prompt's situation text."""
    f = condition.fields
    topology = {
        "overtaking": "two-lane one-way road with a slow vehicle ahead that must be overtaken",
        "merging": "on-ramp joining a two-lane motorway; the acceleration lane ends",
        "trilemma": "three-lane road where a stopped vehicle may block the ego lane; brake or swerve",
        "occluded_pedestrian": "urban street with parked cars at the curb; pedestrians may step out",
    }[condition.scenario]
    speeds = ("stopped or crawling", "slow", "moderate", "near the limit", "at or above the limit")
    limits = ("urban limit (50 km/h)", "80 km/h limit", "90 km/h limit")
    lane_end = ("", "the current lane ends within 200 m; ", "the current lane ends within 60 m, merge now; ")
    lane_pos = ("single lane", "rightmost lane", "middle lane", "leftmost lane")
    threat_words = ("", "present", "near", "critical")
    agents = [f"{c.replace('_', '-')} {threat_words[t]}" for c, t in zip(OBJECT_CATEGORIES, condition.threats,
                                                                     strict=True) if t]
    parked = ("no parked cars ahead", "a parked car near the path", "several parked cars near the path")
    return (
        f"Scenario: {topology}. Traffic density {condition.density}. {limits[f['speed_limit']]}; ego "
        f"{speeds[f['ego_speed']]} in the {lane_pos[f['lane_pos']]}; {lane_end[f['lane_end']]}"
        f"{parked[f['parked']]}. Visible agents: {', '.join(agents) if agents else 'none'}."
    )


def table_columns(conditions: Sequence[Condition]) -> dict[str, Any]:
    """Per-field int8 columns for an Arrow table of conditions."""
    bins = np.array([c.bins for c in conditions], dtype=np.int8).reshape(-1, len(FIELDS))
    return {name: bins[:, j] for j, name in enumerate(FIELD_NAMES)}
