"""The condition grid: keys, canonical bytes, prompt hashes, and binning of observations."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hcrmp_data.hints.conditions import (
    FIELD_NAMES,
    FIELDS,
    GRID_SIZE,
    OBJECT_CATEGORIES,
    VECTOR_DIM,
    Condition,
    ConditionError,
    condition_from_obs,
    condition_vector,
    describe,
)
from hcrmp_data.sim.observation import AGENT_SCALE, obs_size

from .conftest import random_conditions


def test_grid_size_is_the_product_of_the_bins() -> None:
    assert GRID_SIZE == math.prod(n for _, n in FIELDS) == 1_698_693_120
    assert len(OBJECT_CATEGORIES) == 9 and VECTOR_DIM == 19


def test_key_round_trip_and_canonical_json() -> None:
    for cond in random_conditions(200, seed=3):
        assert Condition.from_key(cond.key) == cond
        assert Condition.from_json(cond.canonical_json()) == cond
        text = cond.canonical_json()
        assert list(json.loads(text)) == sorted(FIELD_NAMES) and " " not in text
    assert Condition.from_key(GRID_SIZE - 1).bins == tuple(n - 1 for _, n in FIELDS)


def test_prompt_hash_depends_on_condition_and_template() -> None:
    a, b = random_conditions(2, seed=1)
    assert a.prompt_hash("t/1") == a.prompt_hash("t/1")
    assert a.prompt_hash("t/1") != a.prompt_hash("t/2")
    assert a.prompt_hash("t/1") != b.prompt_hash("t/1")
    assert len(a.prompt_hash("t/1")) == 16


def test_bad_fields_are_errors_naming_the_field() -> None:
    fields = random_conditions(1)[0].fields
    with pytest.raises(ConditionError, match="obj_front"):
        Condition.from_fields({**fields, "obj_front": 4})
    with pytest.raises(ConditionError, match="colour"):
        Condition.from_fields({**fields, "colour": 1})
    with pytest.raises(ConditionError, match="density"):
        Condition.from_fields({k: v for k, v in fields.items() if k != "density"})


def _obs(speed: float = 20.0, limit: float = 25.0, lane: int = 0, lanes: int = 2, lane_end: float = 200.0,
         agents: list[list[float]] | None = None) -> np.ndarray:
    o = np.zeros(obs_size(), dtype=np.float32)
    o[0], o[5], o[9], o[10], o[11] = speed / 30, limit / 30, lane / 3, lanes / 3, lane_end / 200
    for k, a in enumerate(agents or []):  # [dx, dy, dvx, dvy, dlane, length, is_ped, is_static]
        o[14 + 9 * k : 14 + 9 * (k + 1)] = np.array([1.0, *a]) / AGENT_SCALE
    return o


def test_condition_from_obs_bins_agents_by_direction_and_threat() -> None:
    agents = [
        [12.0, 0.0, -8.0, 0.0, 0, 4.5, 0, 0],  # ahead in lane, closing at 8 m/s, gap 7.5 m: TTC < 1 s
        [-30.0, 3.2, 2.0, 0.0, 1, 4.5, 0, 0],  # far behind on the left, slowly closing
        [1.0, -3.2, 0.0, 0.0, -1, 4.5, 0, 0],  # beside on the right
        [20.0, -2.0, -20.0, 1.0, -1, 0.5, 1, 0],  # a pedestrian 20 m ahead near the path
        [25.0, -2.8, -20.0, 0.0, -1, 4.5, 0, 1],  # a parked car ahead on the right
    ]
    cond = condition_from_obs(_obs(agents=agents), "occluded_pedestrian", "high")
    f = cond.fields
    assert (f["scenario"], f["density"], f["lane_pos"], f["lane_end"]) == (3, 2, 1, 0)
    assert f["ego_speed"] == 3 and f["speed_limit"] == 2
    assert f["obj_front"] == 3 and f["obj_rear_left"] == 1 and f["obj_right"] >= 2
    assert f["obj_pedestrian"] == 3 and f["parked"] == 1 and f["obj_front_right"] >= 1
    assert f["obj_left"] == 0 and f["obj_rear"] == 0
    text = describe(cond)
    assert "pedestrian critical" in text and "density high" in text


def test_empty_road_and_lane_end() -> None:
    cond = condition_from_obs(_obs(speed=2.0, lanes=1, lane_end=40.0), "merging", "low")
    assert cond.threats == (0,) * 9
    assert (cond["ego_speed"], cond["lane_pos"], cond["lane_end"]) == (0, 0, 2)


def test_observation_shape_is_checked() -> None:
    with pytest.raises(ConditionError, match="entries"):
        condition_from_obs(np.zeros(10), "merging", "low")


def test_condition_vector_separates_scenarios_first() -> None:
    a = Condition.from_key(0)
    b = Condition(tuple([1, *a.bins[1:]]))
    c = Condition(tuple([0, *a.bins[1:7], *([3] * 9)]))
    va, vb, vc = (condition_vector(x) for x in (a, b, c))
    assert va.dtype == np.float32 and va.shape == (VECTOR_DIM,)
    assert np.linalg.norm(va - vb) > np.linalg.norm(va - vc) > 0  # another scenario is farther than any object
