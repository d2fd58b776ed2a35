"""Small, realistic tables and specs for the store tests.

Kinds are prefixed `tst_` so that no area's registered schema (e.g. for `rollout`) applies to them.
"""

from __future__ import annotations

import pyarrow as pa

from hcrmp_data.store import ArtifactSpec


def steps_table(episodes: int = 3, steps: int = 4) -> pa.Table:
    """Rollout-like rows, deliberately out of (episode, step) order."""
    rows = [(e, s) for s in reversed(range(steps)) for e in reversed(range(episodes))]
    return pa.table(
        {
            "episode": pa.array([e for e, _ in rows], type=pa.int32()),
            "step": pa.array([s for _, s in rows], type=pa.int32()),
            "speed": pa.array([0.5 * e + 0.25 * s for e, s in rows], type=pa.float32()),
            "lane": pa.array([f"lane_{e % 2}" for e, _ in rows]),
        }
    )


def spec(kind: str = "tst_rollout", **overrides: object) -> ArtifactSpec:
    fields: dict[str, object] = {
        "kind": kind,
        "format_version": 1,
        "impl_version": 1,
        "config": {"seed": 7, "density": "high", "gamma": 0.99},
    }
    fields.update(overrides)
    return ArtifactSpec(**fields)  # type: ignore[arg-type]
