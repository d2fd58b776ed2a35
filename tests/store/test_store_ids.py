"""Artifact ids: deterministic, sensitive to everything that shapes content, blind to the rest."""

from __future__ import annotations

import dataclasses
import re

import pytest

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import ArtifactSpec, is_artifact_id, kind_of

from .helpers import spec


def test_same_spec_same_id_and_shape() -> None:
    a, b = spec(), spec()
    assert a.id == b.id
    assert re.fullmatch(r"tst_rollout-[0-9a-f]{16}", a.id)
    assert is_artifact_id(a.id) and kind_of(a.id) == "tst_rollout"


def test_known_answer_id() -> None:
    # Pinned: changing the identity document renames every artifact on every user's disk.
    # If this fails on purpose, bump ids.ID_SCHEME and update the value below.
    s = ArtifactSpec(kind="kb", format_version=1, impl_version=1, config={"dim": 384, "model": "minilm"})
    assert s.id == "kb-7a32a627a50b8a2a"


def test_key_order_does_not_matter_but_values_do() -> None:
    a = spec(config={"seed": 7, "gamma": 0.99})
    b = spec(config={"gamma": 0.99, "seed": 7})
    assert a.id == b.id
    assert spec(config={"seed": 8, "gamma": 0.99}).id != a.id
    assert spec(config={"seed": 7, "gamma": 0.990001}).id != a.id


@pytest.mark.parametrize(
    "change",
    [{"impl_version": 2}, {"format_version": 2}, {"kind": "hints"}, {"inputs": ("kb-0123456789abcdef",)}],
)
def test_everything_that_shapes_content_changes_the_id(change: dict[str, object]) -> None:
    assert spec(**change).id != spec().id


def test_input_order_is_meaningful_and_determinism_is_not_identity() -> None:
    one, two = "kb-0123456789abcdef", "rollout-fedcba9876543210"
    assert spec(inputs=(one, two)).id != spec(inputs=(two, one)).id
    assert spec(determinism="exact").id == spec(determinism="platform").id


def test_dataclass_config_is_the_same_as_its_dict() -> None:
    @dataclasses.dataclass
    class Cfg:
        seed: int = 7
        density: str = "high"
        gamma: float = 0.99

    assert spec(config=Cfg()).id == spec().id
    assert spec(config=Cfg()).config == {"seed": 7, "density": "high", "gamma": 0.99}


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"kind": "Bad-Kind"}, "artifact kind 'Bad-Kind' is invalid"),
        ({"impl_version": 0}, "impl_version must be an integer >= 1"),
        ({"config": {"x": float("nan")}}, "no NaN"),
        ({"config": {"x": object()}}, "not canonical JSON"),
        ({"inputs": "kb-0123456789abcdef"}, "not one string"),
        ({"inputs": ("not an id",)}, "is not an artifact id"),
        ({"determinism": "sometimes"}, "determinism must be one of"),
    ],
)
def test_invalid_specs_are_explained(fields: dict[str, object], message: str) -> None:
    with pytest.raises(HcrmpError, match=re.escape(message)):
        spec(**fields)


def test_kind_of_rejects_non_ids() -> None:
    with pytest.raises(HcrmpError, match="is not an artifact id"):
        kind_of("kb")
