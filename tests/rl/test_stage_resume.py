"""A killed train run resumes from its last completed update: deterministic, not byte-identical (SUMO)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from hcrmp_data.rl.config import TrainConfig
from hcrmp_data.rl.train_stage import train_checkpoint

CONFIG = TrainConfig(method="ppo", scenario="overtaking", density="low", steps=128, seed=1,
                     ppo={"n_envs": 2, "n_steps": 32, "minibatch_size": 32, "n_epochs": 1,
                          "network": {"frames": 1, "gru_size": 0}})


class Killed(Exception):
    """Stands in for a SIGKILL after update 1 was checkpointed (update 2's checkpoint never written)."""


def interrupted_then_resumed(home: Path) -> str:
    def kill_at_update_2(row: Any, shares: dict[str, float]) -> None:
        if row.update == 2:
            raise Killed

    with pytest.raises(Killed):
        train_checkpoint(home, CONFIG, progress=kill_at_update_2)
    tmp = list((home / "artifacts" / ".tmp").iterdir())
    assert any((t / "run" / "last" / "manifest.json").is_file() for t in tmp)  # update 1's checkpoint survived
    seen: list[int] = []
    result = train_checkpoint(home, CONFIG, progress=lambda row, shares: seen.append(row.update))
    assert seen == [2]  # only the missing update ran
    assert [r["update"] for r in result.artifact.table("curve").to_pylist()] == [1, 2]
    return str(result.artifact.manifest["content_hash"])


def test_resume_is_deterministic_but_not_byte_identical(tmp_path: Path) -> None:
    a = interrupted_then_resumed(tmp_path / "a")
    b = interrupted_then_resumed(tmp_path / "b")
    whole = train_checkpoint(tmp_path / "c", CONFIG)
    assert a == b  # same interruption point => same bytes
    # an uninterrupted run's episodes ran across the checkpoint; the resumed run restarted them
    assert whole.artifact.manifest["content_hash"] != a
