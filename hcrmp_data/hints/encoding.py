"""ASR encoding: a parsed hint's scenario class and critical agents as the vectors the policy sees.

* Scenario level, 4 dims: one-hot over ``prompts.SCENARIO_LABELS`` (overtaking, merging,
  emergency_obstacle, urban_pedestrian).
* Object level, 9 dims, one per ``conditions.OBJECT_CATEGORIES`` (front, front_left, left, rear_left,
  rear, rear_right, right, front_right, pedestrian): the criticality of the most critical agent the
  LLM named in that category, low 1/3, medium 2/3, high 1; 0 when it named none there.
* Low-density compensation: with fewer than ``COMPENSATION_MIN_AGENTS`` categories occupied (sparse
  traffic), every empty category gets ``COMPENSATION_VALUE``, a free-space baseline below the lowest
  criticality. A sparse scene then keeps a vector of comparable mass instead of an almost all-zero one
  the policy cannot tell from "the LLM answered nothing", and no baseline can be read as an agent.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hcrmp_data.hints.conditions import OBJECT_CATEGORIES
from hcrmp_data.hints.prompts import CRITICALITY_LABELS, SCENARIO_LABELS

SCENARIO_DIM = len(SCENARIO_LABELS)
OBJECT_DIM = len(OBJECT_CATEGORIES)
COMPENSATION_MIN_AGENTS = 2
COMPENSATION_VALUE = 0.1


def scenario_vector(scenario_class: str) -> np.ndarray:
    """float32 [4] one-hot of the scenario class."""
    out = np.zeros(SCENARIO_DIM, dtype=np.float32)
    out[SCENARIO_LABELS.index(scenario_class)] = 1.0
    return out


def object_vector(agents: Sequence[tuple[str, str]], compensate: bool = True) -> np.ndarray:
    """float32 [9] from ``(direction, criticality)`` pairs, with the low-density compensation."""
    out = np.zeros(OBJECT_DIM, dtype=np.float32)
    for direction, criticality in agents:
        level = (CRITICALITY_LABELS.index(criticality) + 1) / len(CRITICALITY_LABELS)
        i = OBJECT_CATEGORIES.index(direction)
        out[i] = max(out[i], level)
    if compensate and int(np.count_nonzero(out)) < COMPENSATION_MIN_AGENTS:
        out[out == 0.0] = COMPENSATION_VALUE
    return out
