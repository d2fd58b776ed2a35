"""Checkpoint I/O that cannot execute code on load: safetensors for tensors, JSON for the rest.

A checkpoint is a directory::

    manifest.json          format, format_version, sha256 of every other file (checked on load);
                           ``checkpoint.json`` instead inside a store artifact (``rl.train_stage``), whose
                           ``manifest.json`` names are the store's (its directory scan takes every one)
    config.json            the training config, as written by ``dataclasses.asdict``
    model.safetensors      the ActorCritic state_dict
    training.safetensors   optimizer tensors ("optimizer/<param>/<key>") and torch's CPU RNG state
    state.json             progress (update, env steps, curve rows), optimizer scalars and param
                           groups, numpy Generator and Python ``random`` states

Nothing here calls ``pickle`` or ``torch.load``: a file that is not what its name says fails the
hash check or the safetensors header parse and raises ``CheckpointError``, without running it.
Writes go to a sibling temporary directory renamed into place, so a run killed mid-save leaves
the previous checkpoint intact.
"""

from __future__ import annotations

import hashlib
import json
import random
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from hcrmp_data.errors import HcrmpError
from hcrmp_data.store.artifact import pruned_files

FORMAT = "hcrmp-ppo-checkpoint"
FORMAT_VERSION = 1
MANIFEST_NAMES = ("manifest.json", "checkpoint.json")  # a plain checkpoint directory's, one inside an artifact
TRAINING_FILE = "training.safetensors"  # what resuming needs beyond evaluation; the one file a shipped copy prunes
_FILES = ("config.json", "model.safetensors", TRAINING_FILE, "state.json")


class CheckpointError(HcrmpError):
    """A checkpoint is missing, corrupted, of another format version, or not a checkpoint at all."""


@dataclass
class Checkpoint:
    """Everything needed to evaluate a policy or continue its training."""

    config: dict[str, Any]  # the training config as a plain dict (rebuild it with config.from_dict)
    model: dict[str, torch.Tensor]  # ActorCritic.state_dict()
    optimizer: dict[str, Any]  # torch optimizer state_dict, ready for load_state_dict
    rng: dict[str, Any]  # see capture_rng
    progress: dict[str, Any]  # update, env_steps, curve rows, ...


def capture_rng(generators: Mapping[str, np.random.Generator]) -> dict[str, Any]:
    """Snapshot of torch's CPU RNG, Python's ``random`` and the named numpy Generators."""
    version, internal, gauss = random.getstate()
    return {
        "torch_cpu": torch.get_rng_state(),
        "python": [version, list(internal), gauss],
        "numpy": {name: g.bit_generator.state for name, g in generators.items()},
    }


def restore_rng(state: Mapping[str, Any], generators: Mapping[str, np.random.Generator]) -> None:
    """Put every RNG captured by ``capture_rng`` back; ``generators`` are updated in place."""
    torch.set_rng_state(state["torch_cpu"])
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    for name, g in generators.items():
        if name not in state["numpy"]:
            raise CheckpointError(f"checkpoint has no RNG state for {name!r}")
        g.bit_generator.state = state["numpy"][name]


def save_checkpoint(
    path: str | Path,
    *,
    config: Mapping[str, Any],
    model: Mapping[str, torch.Tensor],
    optimizer: Mapping[str, Any],
    rng: Mapping[str, Any],
    progress: Mapping[str, Any],
    manifest_name: str = "manifest.json",
) -> Path:
    """Write a checkpoint directory at ``path`` (replacing one that is there) and return it."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    meta = {"format": FORMAT, "format_version": str(FORMAT_VERSION)}
    # safetensors keeps header metadata in a hash map whose order varies per process: one key only,
    # so the same tensors always give the same file bytes.
    header = {"format": f"{FORMAT}/{FORMAT_VERSION}"}

    opt_tensors: dict[str, torch.Tensor] = {}
    opt_scalars: dict[str, dict[str, Any]] = {}
    for param_id, slots in optimizer["state"].items():
        for key, value in slots.items():
            if isinstance(value, torch.Tensor):
                opt_tensors[f"optimizer/{param_id}/{key}"] = value.detach().contiguous()
            else:
                opt_scalars.setdefault(str(param_id), {})[key] = value
    training = {**opt_tensors, "rng/torch_cpu": rng["torch_cpu"].contiguous()}

    save_file({k: v.detach().contiguous() for k, v in model.items()}, tmp / "model.safetensors", header)
    save_file(training, tmp / TRAINING_FILE, header)
    _write_json(tmp / "config.json", dict(config))
    state = {
        "progress": dict(progress),
        "optimizer": {"param_groups": optimizer["param_groups"], "scalars": opt_scalars},
        "rng": {"python": rng["python"], "numpy": rng["numpy"]},
    }
    _write_json(tmp / "state.json", state)
    manifest = {**meta, "format_version": FORMAT_VERSION, "sha256": {f: _sha256(tmp / f) for f in _FILES}}
    if manifest_name not in MANIFEST_NAMES:
        raise ValueError(f"manifest_name must be one of {MANIFEST_NAMES}, got {manifest_name!r}")
    _write_json(tmp / manifest_name, manifest)

    old = path.with_name(path.name + ".old")
    if path.exists():
        shutil.rmtree(old, ignore_errors=True)
        path.rename(old)
    tmp.rename(path)
    shutil.rmtree(old, ignore_errors=True)
    return path


def load_checkpoint(path: str | Path, *, training_state: bool = True) -> Checkpoint:
    """Read and verify a checkpoint directory; every failure is a ``CheckpointError`` naming the file.

    ``training_state=False`` reads what evaluation needs (config, weights, progress) and leaves the
    optimizer and RNG state unread and empty: it also loads a shipped checkpoint whose
    ``training.safetensors`` was pruned (``store.prune``) to save space.
    """
    path = Path(path)
    manifest = _read_json(manifest_path(path))
    if manifest.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an hcrmp-data PPO checkpoint (format {manifest.get('format')!r})")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {manifest.get('format_version')!r}, this hcrmp-data reads "
            f"version {FORMAT_VERSION}; retrain, or load it with the hcrmp-data release that wrote it"
        )
    hashes = manifest.get("sha256", {})
    for name in _FILES if training_state else tuple(f for f in _FILES if f != TRAINING_FILE):
        file = path / name
        if not file.is_file():
            pruned = name == TRAINING_FILE and f"{path.name}/{name}" in pruned_files(path.parent)
            raise CheckpointError(
                f"{file}: missing from the checkpoint"
                + ("; its optimizer state was pruned (a shipped reference checkpoint): it evaluates, but to "
                   "resume training merge the home that trained it (`hcrmp-data merge`) or retrain" if pruned else "")
            )
        if _sha256(file) != hashes.get(name):
            raise CheckpointError(
                f"{file}: sha256 does not match {manifest_path(path).name}; the file is corrupted or was replaced"
            )

    model = load_weights(path / "model.safetensors")
    state = _read_json(path / "state.json")
    if not training_state:
        return Checkpoint(config=_read_json(path / "config.json"), model=model, optimizer={}, rng={},
                          progress=state["progress"])
    training = load_weights(path / TRAINING_FILE)
    opt_state: dict[int, dict[str, Any]] = {}
    for key, tensor in training.items():
        if key.startswith("optimizer/"):
            _, param_id, slot = key.split("/", 2)
            opt_state.setdefault(int(param_id), {})[slot] = tensor
    for param_id, slots in state["optimizer"]["scalars"].items():
        opt_state.setdefault(int(param_id), {}).update(slots)
    optimizer = {"state": opt_state, "param_groups": state["optimizer"]["param_groups"]}
    rng = {"torch_cpu": training["rng/torch_cpu"], **state["rng"]}
    return Checkpoint(
        config=_read_json(path / "config.json"),
        model=model,
        optimizer=optimizer,
        rng=rng,
        progress=state["progress"],
    )


def manifest_path(path: str | Path) -> Path:
    """The checkpoint's manifest file: ``manifest.json``, else ``checkpoint.json`` (inside an artifact)."""
    path = Path(path)
    for name in MANIFEST_NAMES[1:]:
        if (path / name).is_file() and not (path / MANIFEST_NAMES[0]).exists():
            return path / name
    return path / MANIFEST_NAMES[0]


def load_weights(path: str | Path) -> dict[str, torch.Tensor]:
    """Tensors of one safetensors file; anything else (a pickle, a truncated file) is refused unread."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such weights file")
    try:
        return load_file(path)
    except Exception as exc:  # safetensors raises its own error types for a bad header
        raise CheckpointError(
            f"{path}: not a valid safetensors file ({exc}); hcrmp-data never unpickles weights, "
            "so convert a .pt/.pkl state_dict with safetensors.torch.save_file first"
        ) from exc


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, sort_keys=True, indent=1, allow_nan=True) + "\n")


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise CheckpointError(f"{path}: missing (is this a checkpoint directory?)") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: not valid JSON ({exc})") from exc
