"""``make reference``'s ``ship`` on a machine of another platform class: the same ids, other bytes.

A platform-class artifact (FAISS retrieval hints, torch weights) rebuilt on another ISA level keeps its
id and gets another content hash. Shipping such a run must replace the old copy, or the new checkpoints
would name inputs whose hashes are not the shipped ones.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hcrmp_data.pipelines.reference import read_index, ship, write_run_lock
from hcrmp_data.store import Store
from tests.store.helpers import spec, steps_table


def _home(root: Path, weights: bytes) -> tuple[Path, str]:
    store = Store(root)

    def fill(writer):  # type: ignore[no-untyped-def]
        writer.write_table("steps", steps_table())
        writer.write_bytes("weights.bin", weights)

    artifact, _ = store.build(spec(determinism="platform"), fill)
    return root, artifact.id


def test_a_rebuilt_platform_artifact_replaces_the_shipped_copy(tmp_path: Path) -> None:
    old_home, aid = _home(tmp_path / "v4", b"\x01" * 64)
    new_home, same = _home(tmp_path / "v3", b"\x02" * 64)
    assert same == aid
    out = tmp_path / "checkpoints"
    ship(old_home, {"train/a": aid}, "smoke", out)
    ship(new_home, {"train/a": aid}, "smoke", out)
    assert (Store(out).path_for(aid) / "weights.bin").read_bytes() == b"\x02" * 64
    assert read_index(out) == {"smoke": {"train/a": aid}}


def test_a_copy_another_profile_ships_is_not_swapped_under_it(tmp_path: Path) -> None:
    old_home, aid = _home(tmp_path / "v4", b"\x01" * 64)
    new_home, _ = _home(tmp_path / "v3", b"\x02" * 64)
    out = tmp_path / "checkpoints"
    ship(old_home, {"train/a": aid}, "paper-lite", out)
    smoke_home = Store(tmp_path / "smoke")
    smoke_old, _ = smoke_home.build(spec(config={"seed": 8}), lambda w: w.write_bytes("weights.bin", b"\x03"))
    ship(smoke_home.home, {"train/b": smoke_old.id}, "smoke", out)
    with pytest.raises(SystemExit, match="paper-lite ship the old copy"):
        ship(new_home, {"train/a": aid}, "smoke", out)
    assert (Store(out).path_for(aid) / "weights.bin").read_bytes() == b"\x01" * 64
    # the refused run deleted nothing: smoke's old entry is whole, as its index still says
    assert read_index(out) == {"paper-lite": {"train/a": aid}, "smoke": {"train/b": smoke_old.id}}
    assert (Store(out).path_for(smoke_old.id) / "weights.bin").read_bytes() == b"\x03"


def test_a_run_lock_pins_the_run_and_not_the_rest_of_its_home(tmp_path: Path) -> None:
    home, aid = _home(tmp_path / "home", b"\x01" * 64)
    Store(home).build(spec(config={"seed": 9}), lambda w: w.write_bytes("weights.bin", b"\x04"))  # another run
    lock = json.loads(write_run_lock(home, {"train/a": aid}, tmp_path / "run.lock").read_text())
    assert set(lock["artifacts"]) == {aid}  # another run's artifact in the same home is not pinned
