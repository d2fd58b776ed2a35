"""The shared config helpers every loader uses."""

from __future__ import annotations

import math

from hcrmp_data.config import deep_merge, finite_json, unknown_and_missing


def test_unknown_and_missing_name_the_first_of_each() -> None:
    assert unknown_and_missing({"b": 1, "zz": 2, "aa": 3}, ("a", "b", "c")) == ("aa", "a")
    assert unknown_and_missing({"a": 1}, ("a", "b"), required=("a",)) == (None, None)
    assert unknown_and_missing({}, ("a", "b"), required=("b", "a")) == (None, "b")


def test_deep_merge_merges_tables_and_leaves_inputs_alone() -> None:
    base = {"ppo": {"lr": 1e-3, "clip": 0.2}, "seed": 0}
    update = {"ppo": {"lr": 3e-4}, "steps": 10}
    assert deep_merge(base, update) == {"ppo": {"lr": 3e-4, "clip": 0.2}, "seed": 0, "steps": 10}
    assert base == {"ppo": {"lr": 1e-3, "clip": 0.2}, "seed": 0}


def test_finite_json_replaces_nan_and_infinities() -> None:
    assert finite_json({"a": [1.0, math.nan], "b": (math.inf,), "c": "x"}) == {"a": [1.0, None], "b": [None], "c": "x"}
