"""Checkpoints round-trip exactly and never execute what they load."""

from __future__ import annotations

import hashlib
import json
import pickle
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from hcrmp_data import seeding
from hcrmp_data.rl.checkpoint import (
    CheckpointError,
    capture_rng,
    load_checkpoint,
    load_weights,
    restore_rng,
    save_checkpoint,
)
from hcrmp_data.rl.networks import ActorCritic, NetworkConfig


def _model_and_optimizer() -> tuple[ActorCritic, torch.optim.Adam]:
    torch.manual_seed(0)
    model = ActorCritic(3, torch.tensor([-2.0]), torch.tensor([2.0]), 2, NetworkConfig(gru_size=8, frames=2))
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, eps=1e-5)
    model.values(torch.randn(4, 2, 3)).sum().backward()
    opt.step()
    return model, opt


def _save(path: Path) -> tuple[ActorCritic, torch.optim.Adam, np.random.Generator]:
    model, opt = _model_and_optimizer()
    gen = seeding.rng(1, "minibatches")
    gen.random(3)
    save_checkpoint(
        path,
        config={"seed": 1, "network": {"frames": 2}},
        model=model.state_dict(),
        optimizer=opt.state_dict(),
        rng=capture_rng({"minibatches": gen}),
        progress={"update": 3, "env_steps": 300, "curve": []},
    )
    return model, opt, gen


def test_round_trip_restores_weights_optimizer_and_rng(tmp_path: Path) -> None:
    model, opt, gen = _save(tmp_path / "ckpt")
    expected_draw, expected_torch = gen.random(5), torch.rand(5)

    ckpt = load_checkpoint(tmp_path / "ckpt")
    assert ckpt.config == {"seed": 1, "network": {"frames": 2}}
    assert ckpt.progress == {"update": 3, "env_steps": 300, "curve": []}
    for key, value in model.state_dict().items():
        assert torch.equal(ckpt.model[key], value), key

    fresh, fresh_opt = _model_and_optimizer()
    fresh.load_state_dict(ckpt.model)
    fresh_opt.load_state_dict(ckpt.optimizer)
    saved, loaded = opt.state_dict()["state"], fresh_opt.state_dict()["state"]
    assert saved.keys() == loaded.keys()
    for param_id, a in saved.items():
        b = loaded[param_id]
        for slot in a:
            assert torch.equal(torch.as_tensor(a[slot]), torch.as_tensor(b[slot])), slot

    other = seeding.rng(99, "anything")
    restore_rng(ckpt.rng, {"minibatches": other})
    np.testing.assert_array_equal(other.random(5), expected_draw)
    assert torch.equal(torch.rand(5), expected_torch)


def test_saving_twice_replaces_the_checkpoint(tmp_path: Path) -> None:
    _save(tmp_path / "ckpt")
    _save(tmp_path / "ckpt")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt"]


class _Hostile:
    """Unpickling this runs ``Path(marker).touch()``: the attack a pickled checkpoint allows."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _write_hostile(path: Path, marker: Path) -> None:
    path.write_bytes(pickle.dumps({"weight": _Hostile(marker)}))


def test_the_hostile_pickle_really_is_hostile(tmp_path: Path) -> None:
    """Control: unpickling the file does run code, so the tests below test something."""
    marker = tmp_path / "pwned"
    _write_hostile(tmp_path / "evil.pkl", marker)
    pickle.loads((tmp_path / "evil.pkl").read_bytes())  # noqa: S301 - the point of the control
    assert marker.exists()


def test_a_hostile_pickle_as_weights_is_refused_without_running(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    evil = tmp_path / "model.safetensors"
    _write_hostile(evil, marker)
    with pytest.raises(CheckpointError, match="not a valid safetensors file.*never unpickles"):
        load_weights(evil)
    assert not marker.exists()


def test_a_hostile_pickle_swapped_into_a_checkpoint_is_refused_without_running(tmp_path: Path) -> None:
    _save(tmp_path / "ckpt")
    marker = tmp_path / "pwned"
    _write_hostile(tmp_path / "ckpt" / "model.safetensors", marker)
    with pytest.raises(CheckpointError, match="model.safetensors: sha256 does not match"):
        load_checkpoint(tmp_path / "ckpt")
    assert not marker.exists()

    # Even with a forged manifest the file is only parsed as safetensors, never unpickled.
    manifest_path = tmp_path / "ckpt" / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["sha256"]["model.safetensors"] = hashlib.sha256(
        (tmp_path / "ckpt" / "model.safetensors").read_bytes()
    ).hexdigest()
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(CheckpointError, match="not a valid safetensors file"):
        load_checkpoint(tmp_path / "ckpt")
    assert not marker.exists()


def test_other_format_versions_and_missing_files_are_named(tmp_path: Path) -> None:
    _save(tmp_path / "ckpt")
    manifest_path = tmp_path / "ckpt" / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["format_version"] = 99
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(CheckpointError, match="format version 99"):
        load_checkpoint(tmp_path / "ckpt")
    with pytest.raises(CheckpointError, match="manifest.json: missing"):
        load_checkpoint(tmp_path / "nowhere")


def test_without_training_state_a_checkpoint_loads_its_weights_only(tmp_path: Path) -> None:
    """What evaluation reads: a shipped copy whose training.safetensors was pruned still loads."""
    model, _, _ = _save(tmp_path / "ckpt")
    (tmp_path / "ckpt" / "training.safetensors").unlink()
    ckpt = load_checkpoint(tmp_path / "ckpt", training_state=False)
    assert ckpt.optimizer == {} and ckpt.rng == {} and ckpt.progress["update"] == 3
    for key, value in model.state_dict().items():
        assert torch.equal(ckpt.model[key], value), key
    with pytest.raises(CheckpointError, match="training.safetensors: missing"):
        load_checkpoint(tmp_path / "ckpt")  # resuming needs it


def test_the_rl_package_never_unpickles() -> None:
    """Static guard: no pickle, and any torch.load must pass weights_only=True."""
    package = Path(__file__).resolve().parents[2] / "hcrmp_data" / "rl"
    for source in package.glob("*.py"):
        text = source.read_text()
        assert not re.search(r"^\s*(import pickle|from pickle)", text, re.M), source
        for call in re.findall(r"torch\.load\(([^)]*)\)", text):
            assert "weights_only=True" in call, source
