"""Exploration noise correlated in time, with the Beta policy's marginal kept (``ppo.action_noise_rho``).

A Beta policy draws each step's action independently of the last. At 10 Hz that is white noise, whose
pushes on the steering mostly cancel: a lane change, one lane width held for seconds, is almost never
drawn. DDPG's Ornstein-Uhlenbeck noise and "pink noise" exploration (Eberhard et al., ICLR 2023)
correlate the noise in time instead. Here a Gaussian copula does it without changing the policy: each
env carries a stationary AR(1) state per correlated action dimension,

    z_t = rho z_(t-1) + sqrt(1 - rho^2) e_t,    e_t ~ N(0, 1),

and that dimension's sample is the inverse CDF of the step's Beta(alpha, beta) at Phi(z_t). Phi(z_t) is
uniform at every step, so each sample still has the step's Beta marginal, and PPO scores it by the
Beta log-density as before. The state restarts from a fresh draw when its episode ends. The draws come
from torch's global generator, the one the Beta samples use, so the run seed fixes them and a checkpoint's
RNG state carries them. Evaluation acts at the Beta mean and never sees this noise.

With ``ppo.action_noise_anneal`` every rho falls linearly to 0 over that share of the updates: correlated
noise to find the long manoeuvres early, white noise (still drawn through the inverse CDF) to refine them.

With ``ppo.action_noise_env_share`` below 1 only the first ``round(share * n_envs)`` envs of the vector env
explore with correlated noise and the others stay white, as Ape-X gives each actor its own exploration rate
(Horgan et al., ICLR 2018): the critics, which value the noisy behaviour policy, then also see what the
policy earns without long excursions, where one that lasts ends in a crash. Measured on SUMO it did not help
(docs/rl.md, "Why hcrmp stands on trilemma/high"); it stays so that those runs can be rebuilt.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from numpy.typing import NDArray
from scipy.special import betaincinv, ndtr

from hcrmp_data.errors import ConfigError


@dataclass
class CopulaNoise:
    """The AR(1) states of N envs for the action dimensions whose rho > 0, and how they resample x."""

    dims: NDArray[np.intp]  # [K] the correlated action dimensions
    rho0: NDArray[np.float64]  # [K] their step-to-step correlation of z as configured
    z: NDArray[np.float64]  # [N, K] the current states, standard normal
    on: NDArray[np.float64]  # [N, 1] 1.0 for an env whose noise is correlated, 0.0 for one that stays white
    rho: NDArray[np.float64] = field(init=False)  # [K] the correlation now (rho0 until annealed)

    def __post_init__(self) -> None:
        self.rho = self.rho0

    @classmethod
    def start(cls, action_noise_rho: Sequence[float], act_dim: int, n_envs: int,
              env_share: float = 1.0) -> CopulaNoise | None:
        """The noise of a run (a first draw of every state), or None where every dimension stays white.

        ``env_share``: the first ``round(env_share * n_envs)`` envs are correlated, the others white.
        """
        if not action_noise_rho:
            return None
        if len(action_noise_rho) != act_dim:
            raise ConfigError(f"ppo.action_noise_rho: {len(action_noise_rho)} values for an action of {act_dim} "
                              f"dimensions; give one per dimension (0: white), or [] for none")
        rho = np.asarray(action_noise_rho, dtype=np.float64)
        dims = np.flatnonzero(rho > 0.0)
        if not len(dims):
            return None
        on = (np.arange(n_envs) < round(env_share * n_envs)).astype(np.float64)[:, None]
        return cls(dims, rho[dims], _normal(n_envs, len(dims)), on)

    def anneal(self, progress: float) -> None:
        """rho = rho0 * (1 - progress), and 0 from progress 1 on (``progress``: the share of the anneal done)."""
        self.rho = self.rho0 * max(0.0, 1.0 - progress)

    def resample(self, x: NDArray[np.float32], conc: NDArray[np.float32], eps: float) -> None:
        """Step every state once and replace ``x[:, dims]`` by the Beta inverse CDF at Phi(z), in place.

        ``x`` is ``[N, A]``, ``conc`` the ``[N, A, 2]`` (alpha, beta) it was drawn from; the result is
        clamped to ``[eps, 1 - eps]`` as the policy's own samples are.
        """
        n, k = self.z.shape
        rho = self.rho * self.on  # [N, K]: 0 for the envs that stay white
        self.z = rho * self.z + np.sqrt(1.0 - rho * rho) * _normal(n, k)
        c = conc[:, self.dims].astype(np.float64)
        x[:, self.dims] = np.clip(betaincinv(c[..., 0], c[..., 1], ndtr(self.z)), eps, 1.0 - eps)

    def restart(self, done: NDArray[np.bool_]) -> None:
        """A fresh state for every env whose episode just ended."""
        if done.any():
            self.z[done] = _normal(int(done.sum()), self.z.shape[1])


def _normal(n: int, k: int) -> NDArray[np.float64]:
    return torch.randn((n, k), dtype=torch.float64).numpy()


def check_noise(action_noise_rho: Sequence[float], action_noise_anneal: float, env_share: float,
                n_envs: int) -> None:
    """Every rho in [0, 1) (1 would freeze the noise at its first draw); an anneal share in [0, 1], with a rho;
    an env share in (0, 1] that leaves at least one env correlated, with a rho."""
    for i, rho in enumerate(action_noise_rho):
        if isinstance(rho, bool) or not isinstance(rho, (int, float)) or not 0.0 <= rho < 1.0:
            raise ConfigError(f"ppo.action_noise_rho[{i}]: must lie in [0, 1) (0: white noise), got {rho!r}")
    if not 0.0 <= action_noise_anneal <= 1.0:
        raise ConfigError(f"ppo.action_noise_anneal: must lie in [0, 1] (0: rho held all run), "
                          f"got {action_noise_anneal}")
    if action_noise_anneal and not any(action_noise_rho):
        raise ConfigError("ppo.action_noise_anneal: there is no rho > 0 to anneal; set ppo.action_noise_rho "
                          "too, e.g. [0, 0.8], or leave the anneal at 0")
    if not 0.0 < env_share <= 1.0 or round(env_share * n_envs) < 1:
        raise ConfigError(f"ppo.action_noise_env_share: must lie in (0, 1] and leave at least one of the "
                          f"ppo.n_envs = {n_envs} envs correlated, got {env_share}")
    if env_share < 1.0 and not any(action_noise_rho):
        raise ConfigError("ppo.action_noise_env_share: there is no rho > 0 to share out; set "
                          "ppo.action_noise_rho too, e.g. [0, 0.8], or leave the share at 1")
