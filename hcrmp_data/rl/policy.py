"""A trained policy: found in a checkpoint directory or artifact, loaded, and driven by its Beta mean.

Evaluation, rollouts with ``--policy`` and ``hcrmp_data.load_policy`` all read the actor through
``load_policy``, which loads the weights only (safetensors, no training state), so a pruned shipped
checkpoint loads too.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from hcrmp_data.config import from_dict
from hcrmp_data.rl.checkpoint import CheckpointError, load_checkpoint
from hcrmp_data.rl.networks import ActorCritic
from hcrmp_data.rl.ppo import PPOConfig
from hcrmp_data.rl.rollout_buffer import push_frame

EnvFn = Callable[[], gym.Env]


def evaluate(model: ActorCritic, env_fn: EnvFn, seeds: Sequence[int]) -> list[float]:
    """Return of one deterministic episode (actions at the Beta mean) per seed."""
    env = env_fn()
    returns = []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        window = np.repeat(np.asarray(obs, dtype=np.float32)[None, None], model.cfg.frames, axis=1)
        total, done = 0.0, False
        while not done:
            with torch.no_grad():
                action = model.to_env_action(model.mean_action(torch.from_numpy(window)))[0].numpy()
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
            push_frame(window, np.asarray(obs, dtype=np.float32)[None], np.zeros(1, dtype=bool))
        returns.append(total)
    env.close()
    return returns


POLICY_DIR = "policy"  # where a checkpoint *artifact* (rl.train_stage) keeps the checkpoint directory


def checkpoint_dir_of(path: str | Path) -> Path:
    """The checkpoint directory of ``path``: itself, or ``path/policy`` for a checkpoint artifact.

    A store artifact's ``manifest.json`` is the store's, so the stage keeps the checkpoint in
    ``policy/`` with its own manifest named ``checkpoint.json``; readers (``load_policy``, the rollout
    worker) accept either path.
    """
    path = Path(path)
    inner = path / POLICY_DIR
    if (inner / "checkpoint.json").is_file() and not (path / "model.safetensors").exists():
        return inner
    return path


def load_policy(path: str | Path) -> ActorCritic:
    """The trained ActorCritic of a checkpoint directory or checkpoint artifact, in eval mode."""
    path = checkpoint_dir_of(path)
    ckpt = load_checkpoint(path, training_state=False)  # weights only: a pruned shipped checkpoint loads too
    config = from_dict(PPOConfig, ckpt.config, where=f"{path}/config.json")
    layout = ckpt.progress.get("layout")
    if not layout:
        raise CheckpointError(f"{path}: state.json has no observation layout; not written by ppo.train")
    low = ckpt.model["act_low"]
    high = low + ckpt.model["act_scale"]
    model = ActorCritic(layout["obs_dim"], low, high, layout["n_critics"], config.network)
    model.load_state_dict(ckpt.model)
    return model.eval()


__all__ = ["POLICY_DIR", "checkpoint_dir_of", "evaluate", "load_policy"]
