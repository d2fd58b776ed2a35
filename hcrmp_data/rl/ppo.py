"""Multi-critic PPO with a Beta policy: the HCRMP learner, readable top to bottom (CleanRL style).

``train`` is a loop of named steps, each a function below it:

    collect_rollout        T steps of N envs under the Beta policy, lambda stored with each step
    critic_advantages      one GAE per critic (safety, efficiency, comfort): the A_i of Eq. 2
    integrate_advantages   A_int = sum_i lambda_i A_i (Eq. 2), then standardised over the batch
    update_policy          n_epochs of minibatches of the clipped objective (Eq. 3) + the value losses
    curve_row              one row of the learning curve

Equation numbers are those of the paper (``HCRMP-paper.tex``): Eq. 1 the discounted-return objective,
Eq. 2 the integrated advantage, Eq. 3 the clipped surrogate. ``lambda`` arrives per env step (fixed
weights from the config, or a ``weight_fn``, which is where the Semantic Cache plugs in). The scale
rule of A_int and the reward normalisation are in ``rl.advantages``; with one critic and lambda = 1
this is ordinary PPO with reward scaling.

Collection uses a Gymnasium vector env in ``SAME_STEP`` autoreset mode: the step that ends an
episode returns the next episode's first observation and puts the real last one in
``info["final_obs"]``, whose value is bootstrapped on truncation (never on termination), so there is
no dummy autoreset step to mask. Component rewards come from ``info["rewards"]`` (a dict, one entry
per name in ``reward_components``; for an ending step, from ``info["final_info"]["rewards"]``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

from hcrmp_data import seeding
from hcrmp_data.config import OMIT_AT_DEFAULT, to_dict
from hcrmp_data.errors import ConfigError
from hcrmp_data.rl.advantages import ReturnScale, check_weights, integrate_advantages
from hcrmp_data.rl.checkpoint import (
    capture_rng,
    load_checkpoint,
    restore_rng,
    save_checkpoint,
)
from hcrmp_data.rl.exploration import CopulaNoise, check_noise
from hcrmp_data.rl.gae import gae
from hcrmp_data.rl.networks import ActorCritic, NetworkConfig
from hcrmp_data.rl.rollout_buffer import EnvCursor, RolloutBuffer, component_rewards, push_frame

EnvFn = Callable[[], gym.Env]
# (current observations [n_envs, obs_dim], the infos returned with them) -> lambda [n_envs, n_critics]
WeightFn = Callable[[NDArray[np.float32], dict[str, Any]], NDArray[np.floating]]


@dataclass(frozen=True)
class PPOConfig:
    """Hyperparameters of one PPO run; unknown keys are rejected by ``hcrmp_data.config.from_dict``."""

    seed: int = 0  # run seed: env seeds, network init, sampling and minibatch order all derive from it
    total_steps: int = 100_000  # env steps to collect (all envs), rounded up to whole rollouts as SB3
    n_envs: int = 4  # parallel envs in the vector env
    n_steps: int = 1024  # steps per env per rollout; batch = n_envs * n_steps
    vector_env: Literal["sync", "async"] = "sync"  # in-process envs, or one subprocess per env
    gamma: float = 0.99  # discount factor, shared by all critics
    gae_lambda: float = 0.95  # GAE lambda
    learning_rate: float = 3e-4  # Adam step size (initial value when annealed)
    anneal_lr: bool = False  # decay the learning rate linearly to 0 over the run
    adam_eps: float = 1e-5  # Adam epsilon (SB3's and CleanRL's PPO value)
    n_epochs: int = 10  # passes over each rollout batch
    minibatch_size: int = 64  # samples per gradient step; must divide the batch
    clip_range: float = 0.2  # PPO ratio clip epsilon
    clip_range_vf: float | None = None  # clip each critic's value change to +-this (None: no clipping)
    ent_coef: float = 0.0  # entropy bonus coefficient (Beta entropy of the [0, 1] action)
    vf_coef: float = 0.5  # weight of the summed per-critic value losses (MSE, as SB3)
    max_grad_norm: float = 0.5  # global gradient-norm clip
    target_kl: float | None = None  # stop an update's epochs once approx KL > 1.5 * this (as SB3)
    normalize_advantage: bool = True  # standardise A_int over each rollout batch (see module doc)
    normalize_reward: bool = False  # divide every critic's reward by the running std of the discounted return
    reward_components: tuple[str, ...] = ()  # info["rewards"] keys, one critic each; () = scalar reward
    critic_weights: tuple[float, ...] = ()  # fixed lambda, >= 0, summing to 1; () = equal weights
    # per action dimension, the step-to-step correlation of its exploration noise, in [0, 1); () or 0: white
    # (rl.exploration; left out of the config's dict while (), so the ids of runs without it hold)
    action_noise_rho: tuple[float, ...] = field(default=(), metadata=OMIT_AT_DEFAULT)
    # share of the updates over which every rho falls linearly to 0 (white from then on); 0: held all run
    action_noise_anneal: float = field(default=0.0, metadata=OMIT_AT_DEFAULT)
    # share of the n_envs whose noise is correlated (the first round(share * n_envs)); the others stay white
    action_noise_env_share: float = field(default=1.0, metadata=OMIT_AT_DEFAULT)
    torch_threads: int = 1  # torch intra-op threads, pinned for reproducible reductions
    network: NetworkConfig = field(default_factory=NetworkConfig)  # actor/critic architecture

    def __post_init__(self) -> None:
        positive = ("total_steps", "n_envs", "n_steps", "n_epochs", "minibatch_size", "torch_threads")
        for name in positive:
            if getattr(self, name) < 1:
                raise ConfigError(f"ppo.{name}: must be >= 1, got {getattr(self, name)}")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"ppo.{name}: must lie in [0, 1], got {getattr(self, name)}")
        for name in ("learning_rate", "adam_eps", "clip_range", "max_grad_norm"):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"ppo.{name}: must be > 0, got {getattr(self, name)}")
        for name in ("ent_coef", "vf_coef"):
            if getattr(self, name) < 0.0:
                raise ConfigError(f"ppo.{name}: must be >= 0, got {getattr(self, name)}")
        for name in ("clip_range_vf", "target_kl"):
            if getattr(self, name) is not None and not getattr(self, name) > 0.0:
                raise ConfigError(f"ppo.{name}: must be > 0 or null, got {getattr(self, name)}")
        if self.vector_env not in ("sync", "async"):
            raise ConfigError(f"ppo.vector_env: {self.vector_env!r} is not one of 'sync', 'async'")
        batch = self.n_envs * self.n_steps
        if batch % self.minibatch_size:
            raise ConfigError(
                f"ppo.minibatch_size: {self.minibatch_size} does not divide the batch "
                f"n_envs * n_steps = {batch}"
            )
        object.__setattr__(self, "reward_components", tuple(self.reward_components))
        object.__setattr__(self, "critic_weights", tuple(float(w) for w in self.critic_weights))
        check_noise(self.action_noise_rho, self.action_noise_anneal, self.action_noise_env_share, self.n_envs)
        object.__setattr__(self, "action_noise_rho", tuple(float(r) for r in self.action_noise_rho))
        if len(set(self.reward_components)) != len(self.reward_components):
            raise ConfigError(f"ppo.reward_components: names repeat in {self.reward_components}")
        if self.critic_weights:
            if len(self.critic_weights) != self.n_critics:
                raise ConfigError(
                    f"ppo.critic_weights: {len(self.critic_weights)} weights for {self.n_critics} critics "
                    f"(reward_components={list(self.reward_components)})"
                )
            check_weights(np.asarray(self.critic_weights)[None], "ppo.critic_weights")
        if isinstance(self.network, dict):  # built directly from a parsed file
            object.__setattr__(self, "network", NetworkConfig(**self.network))

    @property
    def n_critics(self) -> int:
        return max(1, len(self.reward_components))

    @property
    def batch_size(self) -> int:
        return self.n_envs * self.n_steps

    @property
    def n_updates(self) -> int:
        return math.ceil(self.total_steps / self.batch_size)

    def weights(self) -> NDArray[np.float64]:
        """The fixed lambda, ``[n_critics]``."""
        if self.critic_weights:
            return np.asarray(self.critic_weights, dtype=np.float64)
        return np.full(self.n_critics, 1.0 / self.n_critics)


class CurveRow(NamedTuple):
    """One learning-curve row, written after every update."""

    update: int  # 1-based update index
    env_steps: int  # env steps collected so far (all envs)
    episodes: int  # episodes that ended during this rollout
    mean_return: float  # their mean scalar return (NaN if none ended)
    policy_loss: float  # clipped surrogate loss, mean over minibatches
    value_loss: tuple[float, ...]  # per critic, mean over minibatches
    entropy: float  # mean policy entropy
    approx_kl: float  # mean approx KL(old || new) over the last epoch's minibatches
    clip_fraction: float  # share of samples whose ratio was clipped
    explained_variance: tuple[float, ...]  # per critic, of the value targets by the rollout values
    learning_rate: float  # Adam step size used in this update
    steps_per_s: float  # env steps per wall second over this update (collection + optimisation)

    def to_dict(self, names: Sequence[str] = ()) -> dict[str, float | int]:
        """Flat dict; per-critic fields become ``value_loss/<name>`` (names default to indices)."""
        out: dict[str, float | int] = {}
        for key, value in self._asdict().items():
            if isinstance(value, tuple):
                labels = list(names) if len(names) == len(value) else [str(i) for i in range(len(value))]
                out.update({f"{key}/{label}": v for label, v in zip(labels, value, strict=True)})
            else:
                out[key] = value
        return out


class TrainResult(NamedTuple):
    """What ``train`` returns: the trained model and its learning curve."""

    model: ActorCritic
    curve: list[CurveRow]
    env_steps: int


def make_vector_env(env_fns: Sequence[EnvFn], kind: Literal["sync", "async"]) -> gym.vector.VectorEnv:
    """A vector env in SAME_STEP autoreset mode, which the collection loop relies on."""
    if kind == "async":
        return gym.vector.AsyncVectorEnv(list(env_fns), autoreset_mode=AutoresetMode.SAME_STEP)
    return gym.vector.SyncVectorEnv(list(env_fns), autoreset_mode=AutoresetMode.SAME_STEP)


def train(
    config: PPOConfig,
    env_fns: Sequence[EnvFn],
    *,
    weight_fn: WeightFn | None = None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = False,
    on_update: Callable[[CurveRow], None] | None = None,
    make_envs: Callable[[Sequence[EnvFn]], gym.vector.VectorEnv] | None = None,
) -> TrainResult:
    """Train a Beta-policy multi-critic PPO agent on ``len(env_fns) == config.n_envs`` envs.

    Args:
        config: hyperparameters; ``config.seed`` is the only source of randomness.
        env_fns: one constructor per env; observations must be flat Boxes (hint features already
            appended, see ``networks``), actions a Box with finite bounds.
        weight_fn: lambda per step, ``(obs [n_envs, obs_dim], infos) -> [n_envs, n_critics]``;
            ``None`` uses ``config.weights()`` at every step.
        checkpoint_dir: when given, a checkpoint is written there after every update.
        resume: continue from the checkpoint in ``checkpoint_dir``. Weights, optimizer, RNG and
            curve are restored exactly; envs start fresh episodes (seeded from the run seed and
            the update index), so a resumed run is deterministic but not byte-identical to an
            uninterrupted one, whose episodes ran across the checkpoint.
        on_update: called with each new curve row (progress bars, loggers), before the checkpoint
            of that update is written.
        make_envs: builds the vector env from ``env_fns`` instead of ``config.vector_env`` (SUMO runs
            use spawned workers with a concurrency limit, ``rl.envs.make_worker_envs``); it must use
            ``SAME_STEP`` autoreset.
    """
    if len(env_fns) != config.n_envs:
        raise ConfigError(f"ppo.n_envs is {config.n_envs} but {len(env_fns)} env constructors were given")
    seeding.pin_threads(config.torch_threads)
    seeding.seed_everything(config.seed)
    shuffle_rng = seeding.rng(config.seed, "ppo", "minibatches")

    envs = make_vector_env(env_fns, config.vector_env) if make_envs is None else make_envs(env_fns)
    try:
        obs_dim, act_dim = _check_spaces(envs)
        T, N, C = config.n_steps, config.n_envs, config.n_critics
        model = ActorCritic(obs_dim, torch.as_tensor(envs.single_action_space.low, dtype=torch.float32),
                            torch.as_tensor(envs.single_action_space.high, dtype=torch.float32), C, config.network)
        optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate, eps=config.adam_eps, foreach=True)
        return_scale = ReturnScale(N, config.gamma) if config.normalize_reward else None
        layout = {"obs_dim": obs_dim, "act_dim": act_dim, "n_critics": C, "frames": config.network.frames}
        ckpt_path = Path(checkpoint_dir) / "last" if checkpoint_dir is not None else None
        progress = _Progress(0, 0, [])
        env_seeds = [seeding.derive_seed(config.seed, "env", i) for i in range(N)]
        if resume:
            progress = _resume(ckpt_path, config, layout, model, optimizer, shuffle_rng, return_scale)
            env_seeds = [seeding.derive_seed(config.seed, "env", i, "resume", progress.update) for i in range(N)]
        weights_of = _weights_source(weight_fn, config.weights(), N)

        cursor = EnvCursor.start(*envs.reset(seed=env_seeds), frames=config.network.frames,
                                 noise=CopulaNoise.start(config.action_noise_rho, act_dim, N,
                                                         config.action_noise_env_share))
        rollout = RolloutBuffer.empty(T, N, config.network.frames, obs_dim, act_dim, C)
        for update in range(progress.update, config.n_updates):
            t_start = time.perf_counter()
            lr = _anneal_learning_rate(optimizer, config, update)
            if cursor.noise is not None and config.action_noise_anneal:
                cursor.noise.anneal(update / (config.action_noise_anneal * config.n_updates))
            finished = collect_rollout(envs, model, rollout, cursor, weights_of, config.reward_components)
            progress.env_steps += T * N
            advantages, returns = critic_advantages(rollout, config, return_scale)
            a_int = integrate_advantages(advantages.reshape(C, -1), rollout.weights.reshape(-1, C),
                                         config.normalize_advantage)
            stats = update_policy(model, optimizer, rollout, a_int, returns, config, shuffle_rng)
            row = curve_row(update, progress.env_steps, finished, stats, rollout, returns, lr,
                            (T * N) / (time.perf_counter() - t_start))
            progress.update += 1
            progress.curve.append(row)
            if on_update is not None:
                on_update(row)
            if ckpt_path is not None:
                _save(ckpt_path, config, model, optimizer, shuffle_rng, return_scale, layout, progress)
        return TrainResult(model, progress.curve, progress.env_steps)
    finally:
        envs.close()


def collect_rollout(
    envs: gym.vector.VectorEnv,
    model: ActorCritic,
    rollout: RolloutBuffer,
    cursor: EnvCursor,
    weights_of: WeightFn,
    components: Sequence[str],
) -> list[float]:
    """Step the envs T times under the current policy, filling ``rollout``; the returns of episodes that ended.

    The action is a Beta sample (the paper's bounded policy, Eq. 1's pi_theta), drawn independently each
    step or, with ``action_noise_rho``, correlated in time with the same marginal (``rl.exploration``).
    lambda of each step comes from ``weights_of`` and is stored with the transition, so Eq. 2 weights
    each sample by the hint it was collected under. Only the draw runs per step: the log-densities and the critics'
    values are computed once over the whole rollout afterwards (elementwise, so the same bits as
    scoring each step alone), since a torch call on one sample costs more in dispatch than in arithmetic.
    With ``network.normalize_obs`` the rollout's observations then join the running statistics, before
    the values are computed: the log-densities are of the stored (alpha, beta), so they stay those of
    the policy that drew each action.
    """
    T, (N, J, obs_dim) = len(rollout.x), cursor.window.shape
    act_low, act_scale = model.act_low.numpy(), model.act_scale.numpy()
    finished: list[float] = []
    for t in range(T):
        weights = weights_of(cursor.obs, cursor.infos)
        with torch.inference_mode():
            x_t, conc = model.draw(torch.from_numpy(cursor.window))
        x, conc_t = x_t.numpy(), conc.numpy()
        if cursor.noise is not None:  # correlated in time, the Beta marginal kept (rl.exploration)
            cursor.noise.resample(x, conc_t, model.cfg.beta_eps)
        rollout.frames[t], rollout.x[t], rollout.conc[t], rollout.weights[t] = cursor.window, x, conc_t, weights

        obs, reward, terminated, truncated, infos = envs.step(act_low + act_scale * x)  # == model.to_env_action(x)
        done = terminated | truncated
        rollout.rewards[:, t] = component_rewards(infos, done, reward, components)
        rollout.scalar[t], rollout.terminated[t], rollout.truncated[t] = reward, terminated, truncated
        bootstrap = np.flatnonzero(truncated & ~terminated)
        if len(bootstrap):  # the value of the real final observation, in its own frame window
            final_obs = np.stack([infos["final_obs"][i] for i in bootstrap]).astype(np.float32)
            final_window = np.concatenate([cursor.window[bootstrap, 1:], final_obs[:, None]], axis=1)
            with torch.inference_mode():
                rollout.final_values[:, t, bootstrap] = model.values(torch.from_numpy(final_window)).numpy()

        cursor.episode_return += reward
        if done.any():
            finished.extend(cursor.episode_return[done].tolist())
            cursor.episode_return[done] = 0.0
        cursor.obs, cursor.infos = obs, infos
        push_frame(cursor.window, np.asarray(obs, dtype=np.float32), done)
        if cursor.noise is not None:
            cursor.noise.restart(done)

    if model.obs_norm is not None:  # the newest frame of every window: each observation acted on, once
        model.obs_norm.update(torch.from_numpy(rollout.frames[:, :, -1]))
    with torch.inference_mode():
        rollout.logp[:] = model.log_prob(model.beta(torch.from_numpy(rollout.conc)), torch.from_numpy(rollout.x))
        flat = torch.from_numpy(rollout.frames.reshape(T * N, J, obs_dim))
        rollout.values[:] = model.values(flat).numpy().reshape(rollout.values.shape)
        rollout.last_values[:] = model.values(torch.from_numpy(cursor.window)).numpy()
    return finished


def critic_advantages(
    rollout: RolloutBuffer, config: PPOConfig, return_scale: ReturnScale | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Each critic's GAE advantages and value targets ``[C, T, N]`` (the A_i of Eq. 2), on scaled rewards.

    With reward normalisation every critic's reward is divided by the one running scale of the
    scalar return (``advantages.ReturnScale``), so the components keep their ratios.
    """
    rewards = rollout.rewards
    if return_scale is not None:
        return_scale.update(rollout.scalar, rollout.dones)
        rewards = rollout.rewards / return_scale.scale
    return gae(rewards, rollout.values, rollout.terminated, rollout.truncated, rollout.final_values,
               rollout.last_values, config.gamma, config.gae_lambda)


class UpdateStats(NamedTuple):
    """What one update's minibatches measured, for the learning curve."""

    policy_loss: list[float]
    value_loss: list[NDArray[np.float32]]  # [C] per minibatch
    entropy: list[float]
    approx_kl: list[float]  # of the last epoch run
    clip_fraction: list[float]


def update_policy(
    model: ActorCritic,
    optimizer: torch.optim.Optimizer,
    rollout: RolloutBuffer,
    a_int: NDArray[np.float64],
    returns: NDArray[np.float64],
    config: PPOConfig,
    shuffle_rng: np.random.Generator,
) -> UpdateStats:
    """``n_epochs`` passes of shuffled minibatches over the rollout, stopping early past ``target_kl`` (as SB3)."""
    C, B = config.n_critics, a_int.size
    batch = _Batch(
        frames=torch.from_numpy(rollout.frames.reshape(B, *rollout.frames.shape[2:])),
        x=torch.from_numpy(rollout.x.reshape(B, -1)),
        logp=torch.from_numpy(rollout.logp.reshape(B)),
        values=torch.from_numpy(rollout.values.reshape(C, B)),
        returns=torch.from_numpy(returns.reshape(C, B).astype(np.float32)),
        neg_adv=torch.from_numpy(-a_int.astype(np.float32)),  # the objective uses -A_int (exact negation)
    )
    stats = UpdateStats([], [], [], [], [])
    for _epoch in range(config.n_epochs):
        stats.approx_kl.clear()
        order = torch.from_numpy(shuffle_rng.permutation(B))
        for start in range(0, B, config.minibatch_size):
            if not minibatch_step(model, optimizer, batch.take(order[start : start + config.minibatch_size]),
                                  config, stats):
                return stats
    return stats


class _Batch(NamedTuple):
    """The rollout flattened to B samples, as tensors; per-critic tensors are ``[C, B]``."""

    frames: torch.Tensor
    x: torch.Tensor
    logp: torch.Tensor
    values: torch.Tensor
    returns: torch.Tensor
    neg_adv: torch.Tensor

    def take(self, mb: torch.Tensor) -> _Batch:
        return _Batch(self.frames[mb], self.x[mb], self.logp[mb], self.values[:, mb], self.returns[:, mb],
                      self.neg_adv[mb])


def minibatch_step(
    model: ActorCritic, optimizer: torch.optim.Optimizer, mb: _Batch, config: PPOConfig, stats: UpdateStats
) -> bool:
    """One gradient step on the clipped objective (Eq. 3) plus the per-critic value losses.

    Returns False, without stepping, when the minibatch's approx KL passed 1.5 x ``target_kl``.
    """
    dist = model.distribution(mb.frames)
    logratio = model.log_prob(dist, mb.x) - mb.logp
    ratio = logratio.exp()
    with torch.no_grad():
        ratio_m1 = ratio - 1.0
        approx_kl = (ratio_m1 - logratio).mean().item()
        stats.clip_fraction.append((ratio_m1.abs() > config.clip_range).float().mean().item())
    stats.approx_kl.append(approx_kl)
    if config.target_kl is not None and approx_kl > 1.5 * config.target_kl:
        return False

    # Eq. 3 as a loss: -min(r A, clip(r) A) = max(r (-A), clip(r) (-A))
    pg_loss = torch.max(mb.neg_adv * ratio,
                        mb.neg_adv * ratio.clamp(1.0 - config.clip_range, 1.0 + config.clip_range)).mean()
    new_values = model.values(mb.frames)  # [C, mb]
    v_err = (new_values - mb.returns) ** 2
    if config.clip_range_vf is not None:
        clipped = mb.values + (new_values - mb.values).clamp(-config.clip_range_vf, config.clip_range_vf)
        v_err = torch.max(v_err, (clipped - mb.returns) ** 2)
    v_loss = v_err.mean(dim=1)  # [C]
    if config.ent_coef:
        entropy = model.entropy(dist).mean()
        loss = pg_loss - config.ent_coef * entropy + config.vf_coef * v_loss.sum()
    else:  # 0 x entropy adds only zeros to the gradient: log the entropy, keep it out of the graph
        with torch.no_grad():
            entropy = model.entropy(dist).mean()
        loss = pg_loss + config.vf_coef * v_loss.sum()

    optimizer.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), config.max_grad_norm, foreach=True)
    optimizer.step()
    stats.policy_loss.append(pg_loss.item())
    stats.value_loss.append(v_loss.detach().numpy())
    stats.entropy.append(entropy.item())
    return True


def curve_row(update: int, env_steps: int, finished: Sequence[float], stats: UpdateStats, rollout: RolloutBuffer,
              returns: NDArray[np.float64], lr: float, steps_per_s: float) -> CurveRow:
    """The learning-curve row of update ``update`` (0-based), with each critic's explained variance."""
    C = len(rollout.values)
    y, v = returns.reshape(C, -1), rollout.values.reshape(C, -1)
    y_var, resid_var = y.var(axis=1), (y - v).var(axis=1)
    explained = np.where(y_var > 0, 1.0 - resid_var / np.where(y_var > 0, y_var, 1.0), np.nan)
    return CurveRow(
        update=update + 1,
        env_steps=env_steps,
        episodes=len(finished),
        mean_return=float(np.mean(finished)) if finished else math.nan,
        policy_loss=_mean(stats.policy_loss),
        value_loss=tuple(float(x) for x in np.mean(stats.value_loss, axis=0)) if stats.value_loss else (math.nan,) * C,
        entropy=_mean(stats.entropy),
        approx_kl=_mean(stats.approx_kl),
        clip_fraction=_mean(stats.clip_fraction),
        explained_variance=tuple(float(e) for e in explained),
        learning_rate=lr,
        steps_per_s=steps_per_s,
    )


def _check_spaces(envs: gym.vector.VectorEnv) -> tuple[int, int]:
    """``(obs_dim, act_dim)``; the loop needs SAME_STEP autoreset, a flat Box state and a bounded Box action."""
    if getattr(envs, "autoreset_mode", AutoresetMode.SAME_STEP) != AutoresetMode.SAME_STEP:
        raise ConfigError(f"make_envs built a vector env in {envs.autoreset_mode} mode; SAME_STEP is required")
    obs_space, act_space = envs.single_observation_space, envs.single_action_space
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise ConfigError(f"env observation space must be a flat Box, got {obs_space}")
    if not isinstance(act_space, gym.spaces.Box) or not (
        np.isfinite(act_space.low).all() and np.isfinite(act_space.high).all()
    ):
        raise ConfigError(f"env action space must be a Box with finite bounds (Beta policy), got {act_space}")
    return obs_space.shape[0], act_space.shape[0]


def _weights_source(weight_fn: WeightFn | None, fixed: NDArray[np.float64], n_envs: int) -> WeightFn:
    """lambda per step: the fixed weights, or ``weight_fn``'s, checked against the simplex."""
    fixed_rows = np.broadcast_to(fixed, (n_envs, len(fixed)))
    if weight_fn is None:
        return lambda obs, infos: fixed_rows

    def checked(obs: NDArray[np.float32], infos: dict[str, Any]) -> NDArray[np.floating]:
        weights = np.asarray(weight_fn(obs, infos))
        if weights.shape != fixed_rows.shape:
            raise ValueError(f"weight_fn returned shape {weights.shape}, expected {fixed_rows.shape}")
        check_weights(weights, "weight_fn")
        return weights

    return checked


def _anneal_learning_rate(optimizer: torch.optim.Optimizer, config: PPOConfig, update: int) -> float:
    """The step size of ``update``: constant, or decayed linearly to 0 over the run (CleanRL's annealing)."""
    lr = config.learning_rate
    if config.anneal_lr:
        lr *= 1.0 - update / config.n_updates
    for group in optimizer.param_groups:
        group["lr"] = lr
    return lr


@dataclass
class _Progress:
    """How far a run is: updates done, env steps collected, the curve so far (what a checkpoint resumes)."""

    update: int
    env_steps: int
    curve: list[CurveRow]


def _save(path: Path, config: PPOConfig, model: ActorCritic, optimizer: torch.optim.Optimizer,
          shuffle_rng: np.random.Generator, return_scale: ReturnScale | None, layout: dict[str, int],
          progress: _Progress) -> None:
    save_checkpoint(
        path,
        config=to_dict(config),
        model=model.state_dict(),
        optimizer=optimizer.state_dict(),
        rng=capture_rng({"minibatches": shuffle_rng}),
        progress={
            "layout": layout,
            "update": progress.update,
            "env_steps": progress.env_steps,
            "curve": [r._asdict() for r in progress.curve],
            **({"return_scale": return_scale.state()} if return_scale is not None else {}),
        },
    )


def _resume(path: Path | None, config: PPOConfig, layout: dict[str, int], model: ActorCritic,
            optimizer: torch.optim.Optimizer, shuffle_rng: np.random.Generator,
            return_scale: ReturnScale | None) -> _Progress:
    """Restore weights, optimizer, RNG and return scale from ``path``; the progress to continue from."""
    if path is None or not path.exists():
        raise ConfigError(f"resume: no checkpoint at {path}; train without resume first")
    ckpt = load_checkpoint(path)
    _check_resumable(config, ckpt.config)
    _check_layout(layout, ckpt.progress.get("layout", {}), path)
    model.load_state_dict(ckpt.model)
    optimizer.load_state_dict(ckpt.optimizer)
    restore_rng(ckpt.rng, {"minibatches": shuffle_rng})
    if return_scale is not None:
        return_scale.load(ckpt.progress["return_scale"])
    curve = [CurveRow(**{k: tuple(v) if isinstance(v, list) else v for k, v in r.items()})
             for r in ckpt.progress["curve"]]
    return _Progress(ckpt.progress["update"], ckpt.progress["env_steps"], curve)


def _check_layout(current: dict[str, int], saved: dict[str, int], path: Path) -> None:
    """The env must present the observation/action layout the checkpoint was trained on."""
    for key, value in current.items():
        if saved.get(key) != value:
            raise ConfigError(
                f"resume: {path} was trained with {key}={saved.get(key)}, the env and config give {value} "
                "(another observation layout: different hint features, frames or reward components?)"
            )


def _check_resumable(config: PPOConfig, saved: dict[str, Any]) -> None:
    """A run resumes only under the config it was started with (``total_steps`` may grow)."""
    current = to_dict(config)
    for key in sorted(set(current) | set(saved)):
        if key == "total_steps":
            continue
        a, b = current.get(key), saved.get(key)
        if _jsonable(a) != _jsonable(b):
            raise ConfigError(f"resume: config key {key!r} is {a!r} now but {b!r} in the checkpoint")


def _jsonable(value: Any) -> Any:
    if isinstance(value, (tuple, list)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    return value


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if len(values) else math.nan


__all__ = [
    "CurveRow",
    "PPOConfig",
    "TrainResult",
    "collect_rollout",
    "critic_advantages",
    "curve_row",
    "make_vector_env",
    "minibatch_step",
    "train",
    "update_policy",
]
