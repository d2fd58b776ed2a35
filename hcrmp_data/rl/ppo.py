"""Multi-critic PPO with a Beta policy: the HCRMP learner, readable top to bottom (CleanRL style).

One critic per reward component, each with its own GAE (and its own truncation bootstrap); the
actor follows the integrated advantage of the paper's Eq. 2,

    A_int = sum_i lambda_i * norm(A_i),

in the clipped objective of Eq. 3. ``lambda`` arrives per env step (fixed weights from the config,
or a ``weight_fn``, which is where the Semantic Cache plugs in) and is stored with the transition.

Scale rule: lambda weights the critics' advantages *on their rewards' own scale*, so ``A_int`` is
the advantage of the lambda-weighted reward ``sum_i lambda_i r_i`` (GAE is linear in the rewards),
and with ``normalize_advantage`` the integrated ``A_int`` is standardised over the rollout batch,
as SB3 and CleanRL standardise a single advantage. A terminal penalty keeps the weight its size
gives it, and a noisy small term (comfort) stays small. With ``normalize_reward`` every critic's
reward is divided by one shared running scale, the standard deviation of the discounted return of
the env's scalar reward (SB3's ``VecNormalize``, CleanRL's ``NormalizeReward``): the value targets
stay near unit scale and the components keep their ratios. With one critic and lambda = 1 this is
ordinary PPO with reward scaling.

Collection uses a Gymnasium vector env in ``SAME_STEP`` autoreset mode: the step that ends an
episode returns the next episode's first observation and puts the real last one in
``info["final_obs"]``, whose value is bootstrapped on truncation (never on termination). There is
no dummy autoreset step to mask. The networks see the last J observations per env; the window
restarts (filled with the first observation) at every episode boundary.

Component rewards come from ``info["rewards"]`` (a dict, one entry per name in
``reward_components``; for an ending step, from ``info["final_info"]["rewards"]``). With no
components configured there is one critic on the scalar reward: vanilla PPO.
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
from hcrmp_data.config import from_dict, to_dict
from hcrmp_data.errors import ConfigError
from hcrmp_data.rl.checkpoint import (
    CheckpointError,
    capture_rng,
    load_checkpoint,
    restore_rng,
    save_checkpoint,
)
from hcrmp_data.rl.gae import gae
from hcrmp_data.rl.networks import ActorCritic, NetworkConfig, beta_entropy, beta_log_prob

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


def check_weights(weights: NDArray[np.floating], where: str) -> None:
    """lambda must be finite, >= 0 and sum to 1 per row (the paper's simplex constraint)."""
    w = np.asarray(weights, dtype=np.float64)
    if not np.isfinite(w).all() or (w < 0).any() or not np.allclose(w.sum(-1), 1.0, atol=1e-5):
        raise ConfigError(f"{where}: weights must be finite, >= 0 and sum to 1 per step; got {w.tolist()}")


def integrate_advantages(
    advantages: NDArray[np.floating], weights: NDArray[np.floating], normalize: bool
) -> NDArray[np.float64]:
    """A_int = sum_i lambda_i * A_i over a batch (Eq. 2), per the module's scale rule.

    Args:
        advantages: ``[n_critics, B]`` per-critic advantages of one rollout batch, on their rewards' scale.
        weights: ``[B, n_critics]`` lambda of each sample.
        normalize: standardise the integrated advantage over the batch.
    """
    a_int = (np.asarray(weights, dtype=np.float64).T * np.asarray(advantages, dtype=np.float64)).sum(axis=0)
    if normalize:
        a_int = (a_int - a_int.mean()) / (a_int.std() + 1e-8)
    return a_int


class ReturnScale:
    """The running std of the discounted return of the scalar reward, SB3's ``VecNormalize`` rule.

    Each env keeps its discounted return ``G = gamma * G + r`` (reset after an episode ends); the
    variance of every G seen so far is tracked with Chan's parallel update, one batch per rollout.
    ``scale`` is what every critic's reward is divided by.
    """

    def __init__(self, n_envs: int, gamma: float) -> None:
        self.gamma = gamma
        self.returns = np.zeros(n_envs)
        self.mean, self.var, self.count = 0.0, 1.0, 1e-4

    def update(self, rewards: NDArray[np.floating], dones: NDArray[np.bool_]) -> None:
        """Fold one rollout's scalar rewards ``[T, N]`` and episode ends ``[T, N]`` into the statistics."""
        seen = np.empty_like(np.asarray(rewards, dtype=np.float64))
        for t in range(len(rewards)):
            self.returns = self.returns * self.gamma + rewards[t]
            seen[t] = self.returns
            self.returns[dones[t]] = 0.0
        batch_mean, batch_var, n = float(seen.mean()), float(seen.var()), seen.size
        delta, total = batch_mean - self.mean, self.count + n
        self.mean += delta * n / total
        self.var = (self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total
        self.count = total

    @property
    def scale(self) -> float:
        return math.sqrt(self.var + 1e-8)

    def state(self) -> dict[str, Any]:
        return {"returns": self.returns.tolist(), "mean": self.mean, "var": self.var, "count": self.count}

    def load(self, state: dict[str, Any]) -> None:
        self.returns = np.asarray(state["returns"], dtype=np.float64)
        self.mean, self.var, self.count = float(state["mean"]), float(state["var"]), float(state["count"])


def push_frame(window: NDArray[np.float32], obs: NDArray[Any], restart: NDArray[np.bool_]) -> None:
    """Slide each env's window ``[n_envs, J, obs_dim]`` by one frame, in place; refill restarted envs."""
    if window.shape[1] > 1:
        window[:, :-1] = window[:, 1:]
    window[:, -1] = obs
    if restart.any():
        window[restart] = obs[restart][:, None]


def _clip_grad_norm(parameters: Sequence[torch.Tensor], max_norm: float) -> None:
    """``torch.nn.utils.clip_grad_norm_(parameters, max_norm)`` for CPU float tensors, op for op (same bits).

    torch's version groups the tensors by device and dtype and checks foreach support on every call,
    Python work that cost as much as the arithmetic on these small networks; this is its foreach path.
    """
    with torch.no_grad():
        grads = [p.grad for p in parameters if p.grad is not None]
        if not grads:
            return
        total_norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
        torch._foreach_mul_(grads, torch.clamp(max_norm / (total_norm + 1e-6), max=1.0))


def make_vector_env(env_fns: Sequence[EnvFn], kind: Literal["sync", "async"]) -> gym.vector.VectorEnv:
    """A vector env in SAME_STEP autoreset mode, which the collection loop relies on."""
    if kind == "async":
        return gym.vector.AsyncVectorEnv(list(env_fns), autoreset_mode=AutoresetMode.SAME_STEP)
    return gym.vector.SyncVectorEnv(list(env_fns), autoreset_mode=AutoresetMode.SAME_STEP)


def _component_rewards(
    infos: dict[str, Any], done: NDArray[np.bool_], reward: NDArray[np.floating], names: Sequence[str]
) -> NDArray[np.float64]:
    """Per-critic rewards ``[n_critics, n_envs]``: the scalar reward, or ``info["rewards"][name]``."""
    if not names:
        return np.asarray(reward, dtype=np.float64)[None]
    out = np.empty((len(names), len(reward)), dtype=np.float64)
    final = infos.get("final_info", {})
    for i in range(len(reward)):
        source = final if done[i] else infos
        rewards = source.get("rewards")
        if not isinstance(rewards, dict) or not source.get("_rewards", np.zeros(len(reward), bool))[i]:
            raise ConfigError(
                f"ppo.reward_components={list(names)}: env {i} returned no info['rewards'] dict; "
                "the env must report each reward component, or set reward_components = []"
            )
        for c, name in enumerate(names):
            if name not in rewards:
                raise ConfigError(
                    f"ppo.reward_components: {name!r} is not in info['rewards'] "
                    f"(the env reports {sorted(k for k in rewards if not k.startswith('_'))})"
                )
            out[c, i] = rewards[name][i]
    return out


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
        if getattr(envs, "autoreset_mode", AutoresetMode.SAME_STEP) != AutoresetMode.SAME_STEP:
            raise ConfigError(f"make_envs built a vector env in {envs.autoreset_mode} mode; SAME_STEP is required")
        obs_space, act_space = envs.single_observation_space, envs.single_action_space
        if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
            raise ConfigError(f"env observation space must be a flat Box, got {obs_space}")
        if not isinstance(act_space, gym.spaces.Box) or not (
            np.isfinite(act_space.low).all() and np.isfinite(act_space.high).all()
        ):
            raise ConfigError(f"env action space must be a Box with finite bounds (Beta policy), got {act_space}")
        obs_dim, act_dim, J = obs_space.shape[0], act_space.shape[0], config.network.frames
        T, N, C = config.n_steps, config.n_envs, config.n_critics

        model = ActorCritic(
            obs_dim,
            torch.as_tensor(act_space.low, dtype=torch.float32),
            torch.as_tensor(act_space.high, dtype=torch.float32),
            C,
            config.network,
        )
        parameters = list(model.parameters())
        optimizer = torch.optim.Adam(parameters, lr=config.learning_rate, eps=config.adam_eps, foreach=True)
        fixed_weights = np.broadcast_to(config.weights(), (N, C))
        act_low, act_scale = model.act_low.numpy(), model.act_scale.numpy()

        return_scale = ReturnScale(N, config.gamma) if config.normalize_reward else None
        curve: list[CurveRow] = []
        start_update, env_steps = 0, 0
        env_seeds = [seeding.derive_seed(config.seed, "env", i) for i in range(N)]
        ckpt_path = Path(checkpoint_dir) / "last" if checkpoint_dir is not None else None
        layout = {"obs_dim": obs_dim, "act_dim": act_dim, "n_critics": C, "frames": J}
        if resume:
            if ckpt_path is None or not ckpt_path.exists():
                raise ConfigError(f"resume: no checkpoint at {ckpt_path}; train without resume first")
            ckpt = load_checkpoint(ckpt_path)
            _check_resumable(config, ckpt.config)
            _check_layout(layout, ckpt.progress.get("layout", {}), ckpt_path)
            model.load_state_dict(ckpt.model)
            optimizer.load_state_dict(ckpt.optimizer)
            restore_rng(ckpt.rng, {"minibatches": shuffle_rng})
            if return_scale is not None:
                return_scale.load(ckpt.progress["return_scale"])
            start_update, env_steps = ckpt.progress["update"], ckpt.progress["env_steps"]
            curve = [CurveRow(**{k: tuple(v) if isinstance(v, list) else v for k, v in r.items()})
                     for r in ckpt.progress["curve"]]
            env_seeds = [seeding.derive_seed(config.seed, "env", i, "resume", start_update) for i in range(N)]

        obs, infos = envs.reset(seed=env_seeds)
        window = np.repeat(np.asarray(obs, dtype=np.float32)[:, None], J, axis=1)
        episode_return = np.zeros(N)

        # Rollout storage, time-major. Per-critic arrays carry a leading critic axis.
        b_frames = np.zeros((T, N, J, obs_dim), dtype=np.float32)
        b_x = np.zeros((T, N, act_dim), dtype=np.float32)  # clamped Beta samples in [eps, 1 - eps]
        b_conc = np.zeros((T, N, act_dim, 2), dtype=np.float32)  # the Beta's (alpha, beta) each x was drawn from
        b_values = np.zeros((C, T, N), dtype=np.float32)
        b_rewards = np.zeros((C, T, N), dtype=np.float64)
        b_scalar = np.zeros((T, N), dtype=np.float64)  # the env's scalar reward: what the return scale tracks
        b_final_values = np.zeros((C, T, N), dtype=np.float32)  # V(real final obs), where truncated
        b_terminated = np.zeros((T, N), dtype=bool)
        b_truncated = np.zeros((T, N), dtype=bool)
        b_weights = np.zeros((T, N, C), dtype=np.float64)

        for update in range(start_update, config.n_updates):
            t_start = time.perf_counter()
            lr = config.learning_rate
            if config.anneal_lr:
                lr *= 1.0 - update / config.n_updates
            for group in optimizer.param_groups:
                group["lr"] = lr

            # ---- collect T steps from each env ----
            finished: list[float] = []
            for t in range(T):
                weights = fixed_weights if weight_fn is None else np.asarray(weight_fn(obs, infos))
                if weight_fn is not None:
                    if weights.shape != (N, C):
                        raise ValueError(f"weight_fn returned shape {weights.shape}, expected {(N, C)}")
                    check_weights(weights, "weight_fn")
                # Per step only what the next env step needs: the draw (== distribution().sample().clamp(eps,
                # 1 - eps)). The critics' values and the log-densities are batched over the whole rollout below:
                # a torch op on one sample costs more in dispatch than in arithmetic.
                with torch.inference_mode():
                    x_t, conc = model.draw(torch.from_numpy(window))
                x = x_t.numpy()
                action = act_low + act_scale * x  # model.to_env_action(x): the same two float32 roundings
                b_frames[t], b_x[t], b_conc[t], b_weights[t] = window, x, conc.numpy(), weights

                obs, reward, terminated, truncated, infos = envs.step(action)
                done = terminated | truncated
                b_rewards[:, t] = _component_rewards(infos, done, reward, config.reward_components)
                b_scalar[t] = reward
                b_terminated[t], b_truncated[t] = terminated, truncated

                any_done = bool(done.any())
                bootstrap = np.flatnonzero(truncated & ~terminated) if any_done else ()
                if len(bootstrap):  # value of the real final observation, in its own frame window
                    final_obs = np.stack([infos["final_obs"][i] for i in bootstrap]).astype(np.float32)
                    final_window = np.concatenate([window[bootstrap, 1:], final_obs[:, None]], axis=1)
                    with torch.inference_mode():
                        b_final_values[:, t, bootstrap] = model.values(torch.from_numpy(final_window)).numpy()

                episode_return += reward
                if any_done:
                    finished.extend(episode_return[done].tolist())
                    episode_return[done] = 0.0
                push_frame(window, np.asarray(obs, dtype=np.float32), done)
            env_steps += T * N
            B = T * N
            with torch.inference_mode():  # elementwise: the same bits as scoring each step's draw on its own
                b_logp = beta_log_prob(torch.from_numpy(b_conc), torch.from_numpy(b_x)).numpy()
                b_values[:] = model.values(torch.from_numpy(b_frames.reshape(B, J, obs_dim))).numpy().reshape(C, T, N)
                last_values = model.values(torch.from_numpy(window)).numpy()

            # ---- per-critic GAE on the scaled rewards, then the integrated advantage ----
            rewards = b_rewards
            if return_scale is not None:
                return_scale.update(b_scalar, b_terminated | b_truncated)
                rewards = b_rewards / return_scale.scale
            advantages, returns = gae(
                rewards, b_values, b_terminated, b_truncated, b_final_values, last_values,
                config.gamma, config.gae_lambda,
            )
            f_frames = torch.from_numpy(b_frames.reshape(B, J, obs_dim))
            f_x = torch.from_numpy(b_x.reshape(B, act_dim))
            f_logp = torch.from_numpy(b_logp.reshape(B))
            f_values = torch.from_numpy(b_values.reshape(C, B))
            f_returns = torch.from_numpy(returns.reshape(C, B).astype(np.float32))
            a_int = integrate_advantages(
                advantages.reshape(C, B), b_weights.reshape(B, C), config.normalize_advantage
            )
            f_neg_adv = torch.from_numpy(-a_int.astype(np.float32))  # the objective uses -A_int (exact negation)

            # ---- optimise the clipped objective and the per-critic value losses ----
            pg_losses, v_losses, entropies, clip_fracs = [], [], [], []
            kls: list[float] = []
            stop = False
            for _epoch in range(config.n_epochs):
                kls = []
                order = torch.from_numpy(shuffle_rng.permutation(B))
                for start in range(0, B, config.minibatch_size):
                    mb = order[start : start + config.minibatch_size]
                    conc = model.concentration(f_frames[mb])  # the Beta's (alpha, beta), [mb, A, 2]
                    logratio = beta_log_prob(conc, f_x[mb]) - f_logp[mb]
                    ratio = logratio.exp()
                    with torch.no_grad():
                        ratio_m1 = ratio - 1.0
                        approx_kl = (ratio_m1 - logratio).mean().item()
                        clip_fracs.append((ratio_m1.abs() > config.clip_range).float().mean().item())
                    kls.append(approx_kl)
                    if config.target_kl is not None and approx_kl > 1.5 * config.target_kl:
                        stop = True
                        break

                    neg_adv = f_neg_adv[mb]
                    pg_loss = torch.max(
                        neg_adv * ratio, neg_adv * ratio.clamp(1.0 - config.clip_range, 1.0 + config.clip_range)
                    ).mean()
                    new_values = model.values(f_frames[mb])  # [C, mb]
                    v_err = (new_values - f_returns[:, mb]) ** 2
                    if config.clip_range_vf is not None:
                        clipped = f_values[:, mb] + (new_values - f_values[:, mb]).clamp(
                            -config.clip_range_vf, config.clip_range_vf
                        )
                        v_err = torch.max(v_err, (clipped - f_returns[:, mb]) ** 2)
                    v_loss = v_err.mean(dim=1)  # [C]
                    if config.ent_coef:
                        entropy = beta_entropy(conc).mean()
                        loss = pg_loss - config.ent_coef * entropy + config.vf_coef * v_loss.sum()
                    else:  # 0 x entropy adds only zeros to the gradient: log the entropy, keep it out of the graph
                        with torch.no_grad():
                            entropy = beta_entropy(conc).mean()
                        loss = pg_loss + config.vf_coef * v_loss.sum()

                    for p in parameters:  # optimizer.zero_grad() (set_to_none) without its profiler hooks
                        p.grad = None
                    loss.backward()
                    _clip_grad_norm(parameters, config.max_grad_norm)
                    optimizer.step()
                    pg_losses.append(pg_loss.item())
                    v_losses.append(v_loss.detach().numpy())
                    entropies.append(entropy.item())
                if stop:
                    break

            y_var = returns.reshape(C, B).var(axis=1)
            resid_var = (returns.reshape(C, B) - b_values.reshape(C, B)).var(axis=1)
            explained = np.where(y_var > 0, 1.0 - resid_var / np.where(y_var > 0, y_var, 1.0), np.nan)
            row = CurveRow(
                update=update + 1,
                env_steps=env_steps,
                episodes=len(finished),
                mean_return=float(np.mean(finished)) if finished else math.nan,
                policy_loss=_mean(pg_losses),
                value_loss=tuple(float(v) for v in np.mean(v_losses, axis=0)) if v_losses else (math.nan,) * C,
                entropy=_mean(entropies),
                approx_kl=_mean(kls),
                clip_fraction=_mean(clip_fracs),
                explained_variance=tuple(float(e) for e in explained),
                learning_rate=lr,
                steps_per_s=(T * N) / (time.perf_counter() - t_start),
            )
            curve.append(row)
            if on_update is not None:
                on_update(row)
            if ckpt_path is not None:
                save_checkpoint(
                    ckpt_path,
                    config=to_dict(config),
                    model=model.state_dict(),
                    optimizer=optimizer.state_dict(),
                    rng=capture_rng({"minibatches": shuffle_rng}),
                    progress={
                        "layout": layout,
                        "update": update + 1,
                        "env_steps": env_steps,
                        "curve": [r._asdict() for r in curve],
                        **({"return_scale": return_scale.state()} if return_scale is not None else {}),
                    },
                )
        return TrainResult(model, curve, env_steps)
    finally:
        envs.close()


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


POLICY_DIR = "policy"  # where a checkpoint *artifact* (rl.stage) keeps the checkpoint directory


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
    "check_weights",
    "checkpoint_dir_of",
    "evaluate",
    "ReturnScale",
    "integrate_advantages",
    "load_policy",
    "make_vector_env",
    "push_frame",
    "train",
]
