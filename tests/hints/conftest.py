"""Fixtures for hint tests: synthetic rollout artifacts (no SUMO) and a small hash-embedder KB."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest

from hcrmp_data.hints.conditions import FIELDS, Condition


def random_conditions(n: int, seed: int = 0, scenario: int | None = None) -> list[Condition]:
    """``n`` random (not necessarily distinct) grid conditions."""
    g = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        bins = [int(g.integers(size)) for _, size in FIELDS]
        if scenario is not None:
            bins[0] = scenario
        out.append(Condition(tuple(bins)))
    return out


def write_rollout(home: Path, conditions: Sequence[Condition], tag: str = "a") -> str:
    """A rollout artifact holding only a conditions table (what gen-hints reads); returns its id."""
    import pyarrow as pa

    import hcrmp_data.rollout.schemas as rs
    from hcrmp_data.hints.conditions import table_columns
    from hcrmp_data.hints.prompts import TEMPLATE_VERSION
    from hcrmp_data.store import ArtifactSpec, Store

    n = len(conditions)
    columns = {
        "episode": pa.array(np.arange(n) // 10, pa.int32()),
        "step": pa.array((np.arange(n) % 10) * 10, pa.int32()),
        "time": pa.array((np.arange(n) % 10).astype(np.float32)),
        "condition_key": pa.array([c.key for c in conditions], pa.int64()),
        "prompt_hash": [c.prompt_hash(TEMPLATE_VERSION) for c in conditions],
        "condition_json": [c.canonical_json() for c in conditions],
        **{k: pa.array(v, pa.int8()) for k, v in table_columns(conditions).items()},
    }
    table = pa.table(columns, schema=rs.arrow_schema(rs.CONDITIONS))
    spec = ArtifactSpec(kind="rollout", format_version=1, impl_version=1, config={"synthetic": tag})
    artifact, _ = Store(home).build(spec, lambda w: w.write_table("conditions", table))
    return artifact.id


@pytest.fixture
def rollout_factory(tmp_path: Path) -> Callable[..., str]:
    def make(conditions: Sequence[Condition], tag: str = "a", home: Path | None = None) -> str:
        return write_rollout(home or tmp_path, conditions, tag)

    return make


@pytest.fixture
def kb_id(tmp_path: Path) -> str:
    """A hash-embedder KB of the shipped corpus in ``tmp_path`` (0.3 s, deterministic)."""
    from hcrmp_data.kb.build import build_kb

    return build_kb(tmp_path, embedder="hash").artifact.id
