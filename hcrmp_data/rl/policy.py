"""A trained policy: found in a checkpoint directory or artifact, loaded, and driven by its Beta mean.

Evaluation, rollouts with ``--policy`` and ``hcrmp_data.load_policy`` all read the actor through
``load_policy``, which loads the weights only (safetensors, no training state), so a pruned shipped
checkpoint loads too.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from hcrmp_data.config import from_dict
from hcrmp_data.rl.checkpoint import CheckpointError, load_checkpoint
from hcrmp_data.rl.networks import ActorCritic
from hcrmp_data.rl.ppo import EnvFn, PPOConfig


class MeanPolicy:
    """A trained ActorCritic acting by its Beta mean over a window of its last J observations.

    Called like the scripted driver: ``reset()`` at each episode start, then ``policy(obs)`` per step
    (a float32 action inside the action box); the first observation of an episode fills the whole
    window. Evaluation, rollouts with ``--policy`` and ``evaluate`` act through it.
    """

    def __init__(self, model: ActorCritic) -> None:
        self.model = model
        self.window: np.ndarray | None = None
        # the action box, once: the clip below runs every evaluation and rollout step
        self._low = model.act_low.numpy().copy()
        self._high = (model.act_low + model.act_scale).numpy()

    def reset(self) -> None:
        self.window = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        if self.window is None:
            self.window = np.repeat(o[None], self.model.cfg.frames, axis=0)
        else:
            self.window = np.concatenate([self.window[1:], o[None]])
        with torch.no_grad():
            action = self.model.to_env_action(self.model.mean_action(torch.from_numpy(self.window[None])))[0]
        return np.clip(action.numpy(), self._low, self._high, dtype=np.float32)


def evaluate(model: ActorCritic, env_fn: EnvFn, seeds: Sequence[int]) -> list[float]:
    """Return of one deterministic episode (actions at the Beta mean) per seed."""
    env = env_fn()
    policy = MeanPolicy(model)
    returns = []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        policy.reset()
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy(obs))
            total += float(reward)
            done = terminated or truncated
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


__all__ = ["POLICY_DIR", "MeanPolicy", "checkpoint_dir_of", "evaluate", "load_policy"]
