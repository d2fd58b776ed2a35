"""The SUMO env as the learner sees it: episode seeds and density, hints at the hint period, workers.

``HintEnv`` wraps one ``HcrmpDrivingEnv`` inside its worker process:

* **Episodes.** It owns the episode seeds: ``reset(seed=s)`` seeds its stream ``rng(s, "episodes")``
  and every episode (including the vector env's autoresets) draws its plan seed from it, in
  [0, 2**31). Evaluation seeds are >= 2**31 (``rl.eval_stage.eval_seeds``), so the two never overlap.
  The density of an episode is the asked one, a uniform draw for ``mixed``, or the curriculum's
  (``methods.curriculum_density`` of the share of the budget spent: all envs step in lockstep, so
  ``local steps * n_envs`` is the run's env-step count, whatever the worker count).
* **Scripted-prefix starts.** A share ``demo_starts`` of training episodes (drawn from each episode's
  seed) first runs the scripted driver for up to ``demo_horizon`` of the time limit, and the learner's
  episode starts where it stopped: DeepMimic's reference-state initialisation, with the scripted
  driver as the reference. The learner then sees the states of an overtake or a merge that its own
  exploration would rarely reach. Evaluation episodes never have a prefix.
* **Standing episodes end (opt-in).** With ``stuck_limit > 0`` (``train.stuck_limit``; 0 by default) a
  training episode in which the ego has stood (speed below ``STUCK_SPEED``) for that many seconds in a
  row ends there (``terminated``, outcome ``stuck``) with the failure's penalty, as a crash: Roach's and
  CaRL's "blocked" episodes in CARLA. It is aimed at learners that stop short of a merge or a crossing
  and wait for the time limit; measured over the 12 cells it helped hcrmp merge and cost other cells as
  much, so it is off by default (docs/rl.md, "Tried: ending standing episodes"). Evaluation episodes
  always run to the time limit, where standing counts as a timeout, as the paper's metrics count it.
* **The time limit as a failure.** With ``timeout_penalty > 0`` (``train.timeout_penalty``: 0.5 by
  default since version 8; ``EnvSpec``'s own default is 0) a training episode that reaches the time
  limit terminates (the time left is in the observation, so the state is Markov and the value target is
  the penalty, not a bootstrap) and pays that share of the failure's penalty, split over the components
  as the crash's. SR counts a timeout as a failure; the share is at most 1, so waiting never costs more
  than crashing. Evaluation episodes are truncated at the limit as before (docs/rl.md, "Version 8").
* **Hints.** At every hint period (step 0, 10, 20, ... = each simulated second) it turns the raw
  observation into a condition (``hints.conditions.condition_from_obs``) and asks its Semantic Cache;
  the hint is held until the next period. The policy's observation is
  ``raw (+ 4 scenario + 9 object ASR entries) (+ 3 lambda)``, in that order, before frame stacking,
  and ``info["hint_weights"]`` is the lambda in force (hint methods only). ``hcrmp-no-scm`` replaces every hint that was
  not delivered in time by zero ASR vectors and equal weights.
* **Rewards.** ``llm-reward`` replaces the scalar reward by ``lambda(hint) . components``;
  ``vlm-reward`` reports the condition key (``info["condition_key"]``) so the parent adds the
  semantic reward (``SemanticReward``, MiniLM loads once, in the parent, never in a worker).

Each env keeps its own cache (a causal memory bank per env), so a run's hints do not depend on
how envs are spread over processes. ``drain_lookups`` hands the lookups logged since the last call
to the parent (``VectorEnv.call``).

Workers: libsumo runs one simulation per process, so every env has its own spawned process; the
``workers`` count is how many of them may simulate at once (Gymnasium's ``max_concurrency``
semaphore), so ``workers < n_envs`` steps the envs in rotation on fewer cores. Each env's
trajectory depends only on its seed and the policy, so results do not depend on ``workers``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import gymnasium as gym
import numpy as np

from hcrmp_data.errors import ConfigError
from hcrmp_data.names import COMPONENTS, DENSITIES, DENSITY_CHOICES
from hcrmp_data.rl.methods import ASR_DIM, WEIGHTS_DIM, Method, curriculum_density, get_method
from hcrmp_data.seeding import rng

if TYPE_CHECKING:
    import pyarrow as pa

EQUAL = np.full(WEIGHTS_DIM, 1.0 / WEIGHTS_DIM)
STUCK_SPEED = 1.0  # m/s: below it the ego counts as standing (the scripted driver's successful stops last <= 4 s)
_SEED_SPACE = 2**31 - 1  # training plan seeds lie in [0, 2**31 - 1)


class HintLike(Protocol):
    """What the wrapper needs from a Semantic Cache answer (``hints.cache.CachedHint``)."""

    outcome: str
    scenario_vec: np.ndarray
    object_vec: np.ndarray
    weights: np.ndarray


class HintSource(Protocol):
    """What the wrapper needs from the Semantic Cache (``hints.cache.SemanticCache``)."""

    def lookup(self, condition: Any, episode: int, step: int) -> HintLike: ...

    def lookups_table(self) -> pa.Table: ...


@dataclass(frozen=True)
class EnvSpec:
    """Everything a worker needs to build one learner env (picklable: it crosses the spawn boundary)."""

    method: str  # --method (methods.METHODS)
    scenario: str  # driving condition
    density: str  # low, medium, high or mixed (curriculum methods ignore it)
    run_seed: int  # the run seed: the SCM draws derive from (run seed, episode, step)
    index: int = 0  # env index within the vector env
    n_envs: int = 1  # envs in the vector env (episode ids interleave: k * n_envs + index)
    total_steps: int = 1  # the run's env-step budget (curriculum progress)
    steps_done: int = 0  # env steps of the run before this env started (a resumed run)
    episode_base: int = 0  # first episode id offset (a resumed run: its episodes get fresh ids)
    hint_period: int = 10  # control steps between hints (10 x 0.1 s = 1 s)
    hints: str | None = None  # hints artifact directory (needed by hint methods)
    home: str | None = None  # store root
    cache: dict[str, Any] = field(default_factory=dict)  # CacheConfig fields
    cache_per_episode: bool = False  # evaluation: a fresh memory bank every episode (worker-independent)
    max_agents: int = 10  # observation slots (sim.observation)
    demo_starts: float = 0.0  # share of training episodes that start after a scripted prefix (module doc)
    demo_horizon: float = 0.5  # the longest prefix, as a share of the scenario's time limit
    stuck_limit: float = 0.0  # s standing that end a training episode as a failure (module doc); 0: never
    timeout_penalty: float = 0.0  # share of the failure's penalty a training episode pays at the time limit

    def __post_init__(self) -> None:
        get_method(self.method)
        if self.density not in DENSITY_CHOICES:
            raise ConfigError(f"--density {self.density!r}: choose one of {', '.join(DENSITY_CHOICES)}")
        if self.hint_period < 1:
            raise ConfigError(f"hint_period: must be >= 1, got {self.hint_period}")
        if get_method(self.method).needs_hints and self.hints is None:
            raise ConfigError(f"--method {self.method} reads hints: give --hints HINTS_ID")


def _open_source(spec: EnvSpec, table: Any, run_seed: int) -> HintSource:
    from hcrmp_data.config import from_dict
    from hcrmp_data.hints.cache import CacheConfig, SemanticCache

    return SemanticCache(table, run_seed, from_dict(CacheConfig, dict(spec.cache), where="scm"))


class HintEnv(gym.Wrapper):
    """One learner env: seeds, density, hints held over the hint period, reward shaping (module doc)."""

    def __init__(self, env: gym.Env, spec: EnvSpec,
                 source_factory: Callable[[EnvSpec, Any, int], HintSource] = _open_source) -> None:
        super().__init__(env)
        self.spec_ = spec
        self.method: Method = get_method(spec.method)
        base = env.observation_space
        if not isinstance(base, gym.spaces.Box) or len(base.shape) != 1:
            raise ConfigError(f"HintEnv needs the flat vector observation, got {base}")
        self.raw_dim = int(base.shape[0])
        extra = self.method.hint_dim
        self.observation_space = gym.spaces.Box(
            np.concatenate([base.low, np.zeros(extra, np.float32)]).astype(np.float32),
            np.concatenate([base.high, np.ones(extra, np.float32)]).astype(np.float32),
            dtype=np.float32,
        )
        self._factory = source_factory
        self._table: Any = None
        self._source: HintSource | None = None
        self._drained: list[pa.Table] = []  # finished per-episode caches' lookups (evaluation)
        self._outcomes: dict[str, int] = {}  # episode outcomes since the last drain_outcomes
        self._taken = 0  # rows of the live cache's log already drained
        self._episodes = rng(spec.run_seed, "episodes", spec.index)
        self._local_episode = -1
        self._local_steps = 0
        self._t = 0
        self._episode_id = 0
        self._density = spec.density
        self._features = np.zeros(extra, np.float32)
        self._weights = EQUAL.copy()
        self._training = False  # the current episode is a training one (not evaluation's fixed seed)
        self._stood = 0  # steps in a row the ego has stood
        self._stuck_steps = 0  # steps of standing that end a training episode (0: never; module doc)
        if spec.stuck_limit > 0:
            from hcrmp_data.sim.rewards import failure_shares
            from hcrmp_data.sim.sumo import STEP_LENGTH

            self._stuck_steps = max(1, math.ceil((spec.stuck_limit - 1e-9) / STEP_LENGTH))
            self._stuck_penalty = failure_shares()
        self._timeout_penalty: dict[str, float] = {}  # each component's penalty at a training time limit (module doc)
        if spec.timeout_penalty > 0:
            from hcrmp_data.sim.rewards import failure_shares

            self._timeout_penalty = {c: spec.timeout_penalty * v for c, v in failure_shares().items()}

    # ---- episodes --------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):  # noqa: ANN201
        options = dict(options or {})
        if seed is not None:
            self._episodes = rng(int(seed), "episodes")
        if "episode_seed" in options:  # evaluation: a fixed seed, density and episode id
            episode_seed = int(options["episode_seed"])
            density = str(options.get("density", self._fixed_density()))
            self._episode_id = int(options.get("episode", 0))
        else:
            density = self._next_density()
            episode_seed = int(self._episodes.integers(0, _SEED_SPACE))
            self._local_episode += 1
            self._episode_id = self.spec_.episode_base + self._local_episode * self.spec_.n_envs + self.spec_.index
        from hcrmp_data.sim.scenarios import make_plan

        self._density = density
        plan = make_plan(self.spec_.scenario, density, episode_seed)
        obs, info = self.env.reset(options={"plan": plan})
        if "episode_seed" not in options:
            obs, info = self._demo_start(plan, obs, info)
        info["density"] = density
        info["episode_id"] = self._episode_id
        self._t = 0
        self._training = "episode_seed" not in options
        self._stood = 0
        if self.method.needs_hints and self.spec_.cache_per_episode:
            self._retire_source()
        self._refresh(obs)
        self._annotate(info, obs)
        return self._observe(obs), info

    def _demo_start(self, plan: Any, obs: np.ndarray, info: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        """Drive a share of training episodes' first steps by the scripted driver (reference-state starts).

        The prefix's length is drawn from the plan seed, so an episode is still fully determined by its
        seed. Its steps are simulated, not learned from: the learner's episode starts at the state where
        the prefix ends, with the time already spent. A prefix that ends the episode is dropped.
        """
        from hcrmp_data.sim.scenarios import SPECS
        from hcrmp_data.sim.scripted import ScriptedDriver
        from hcrmp_data.sim.sumo import STEP_LENGTH

        g = rng(plan.seed, "demo-start")
        if g.random() >= self.spec_.demo_starts:
            return obs, info
        longest = max(1, int(self.spec_.demo_horizon * SPECS[plan.scenario].time_limit / STEP_LENGTH))
        driver = ScriptedDriver(limits=self.env.unwrapped.limits, max_agents=self.spec_.max_agents)
        for _ in range(int(g.integers(1, longest + 1))):
            obs, _, terminated, truncated, _ = self.env.step(driver(obs))
            if terminated or truncated:
                return self.env.reset(options={"plan": plan})
        return obs, info

    def _end_if_stuck(self, reward: float, info: dict[str, Any]) -> tuple[bool, float]:
        """Count the steps the ego has stood; at ``stuck_limit`` end the episode as a failure (module doc).

        The failure's penalty is the crash's, shared by the components as the task is (``sim.rewards``),
        so every method, one critic or three, sees it as it sees a crash.
        """
        env = self.env.unwrapped
        self._stood = self._stood + 1 if env.ego.speed < STUCK_SPEED else 0
        if self._stood < self._stuck_steps:
            return False, reward
        info["outcome"] = "stuck"
        return True, self._pay(reward, info, self._stuck_penalty)

    def _pay(self, reward: float, info: dict[str, Any], penalty: dict[str, float]) -> float:
        """Add a failure's ``penalty`` to each component in ``info`` and return the scalar reward with it."""
        info["rewards"] = {c: info["rewards"][c] + penalty[c] for c in COMPONENTS}
        return reward + self.env.unwrapped.weights.combine(penalty)

    def _fixed_density(self) -> str:
        return "medium" if self.spec_.density == "mixed" else self.spec_.density

    def _next_density(self) -> str:
        if self.method.density == "curriculum":
            done = self.spec_.steps_done + self._local_steps * self.spec_.n_envs
            return curriculum_density(done / max(self.spec_.total_steps, 1))
        if self.spec_.density == "mixed":
            return DENSITIES[int(self._episodes.integers(len(DENSITIES)))]
        return self.spec_.density

    def step(self, action: Any):  # noqa: ANN201
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._t += 1
        self._local_steps += 1
        if self._training and self._stuck_steps and not (terminated or truncated):
            terminated, reward = self._end_if_stuck(float(reward), info)
        if self._training and truncated and self._timeout_penalty:
            # the time left is observed, so the time limit may end the episode as a terminal failure (module doc).
            # One failure per episode: the sim truncates only a step that did not terminate, and the stuck check
            # above skips a truncated step, so on the limit's step the timeout's penalty is the one paid.
            terminated, truncated, reward = True, False, self._pay(float(reward), info, self._timeout_penalty)
        if terminated or truncated:
            outcome = str(info.get("outcome", "timeout" if truncated else "terminated"))
            self._outcomes[outcome] = self._outcomes.get(outcome, 0) + 1
        if self.method.reward == "hint":
            rewards = info["rewards"]
            info["env_reward"] = reward  # the env's own scalar, what evaluation reports for every method
            reward = float(sum(w * rewards[c] for w, c in zip(self._weights, COMPONENTS, strict=True)))
        if not (terminated or truncated) and self._t % self.spec_.hint_period == 0:
            self._refresh(obs)
        self._annotate(info, obs)
        return self._observe(obs), reward, terminated, truncated, info

    # ---- hints -----------------------------------------------------------------------------------
    def _condition(self, obs: np.ndarray) -> Any:
        from hcrmp_data.hints.conditions import condition_from_obs

        return condition_from_obs(obs, self.spec_.scenario, self._density, self.spec_.max_agents)

    def _refresh(self, obs: np.ndarray) -> None:
        """Ask the cache for the current condition's hint (the hint period's start)."""
        if not self.method.needs_hints:
            self._weights = EQUAL.copy()
            return
        hint = self._cache().lookup(self._condition(obs), self._episode_id, self._t)
        if hint.outcome != "delivered" and self.method.fallback == "equal":
            asr, weights = np.zeros(ASR_DIM, np.float32), EQUAL.copy()
        else:
            asr = np.concatenate([hint.scenario_vec, hint.object_vec]).astype(np.float32)
            weights = np.asarray(hint.weights, np.float64)
        weights = weights / weights.sum()
        self._weights = weights
        parts = []
        if self.method.asr:
            parts.append(asr)
        if self.method.weights_in_obs:
            parts.append(weights.astype(np.float32))
        self._features = np.concatenate(parts).astype(np.float32) if parts else np.zeros(0, np.float32)

    @property
    def hint_weights(self) -> np.ndarray:
        """The lambda in force (equal weights for methods without hints)."""
        return self._weights.copy()

    def _annotate(self, info: dict[str, Any], obs: np.ndarray) -> None:
        if self.method.needs_hints:  # only what the learner reads: infos cross the worker pipe every step
            info["hint_weights"] = self._weights.copy()
        if self.method.reward == "semantic":
            info["condition_key"] = np.int64(self._condition(obs).key)

    def _observe(self, obs: np.ndarray) -> np.ndarray:
        if not len(self._features):
            return np.asarray(obs, np.float32)
        return np.concatenate([np.asarray(obs, np.float32), self._features])

    def _cache(self) -> HintSource:
        if self._source is None:
            if self._table is None:
                from hcrmp_data.store import Store

                artifact = Store(self.spec_.home).open(self.spec_.hints)
                self._table = artifact.table("hints")
            self._source = self._factory(self.spec_, self._table, self.spec_.run_seed)
            self._taken = 0
        return self._source

    def _retire_source(self) -> None:
        if self._source is not None:
            rest = self._source.lookups_table().slice(self._taken)
            if rest.num_rows:
                self._drained.append(rest)
            self._source = None

    def drain_outcomes(self) -> dict[str, int]:
        """Episode outcomes (success, collision, off_road, timeout, stuck) counted since the last call."""
        out, self._outcomes = self._outcomes, {}
        return out

    def drain_lookups(self) -> pa.Table | None:
        """The lookups logged since the last call (schema ``hints.schemas.LOOKUPS``), or None."""
        import pyarrow as pa

        tables = list(self._drained)
        self._drained = []
        if self._source is not None:
            table = self._source.lookups_table()
            tables.append(table.slice(self._taken))
            self._taken = table.num_rows
        tables = [t for t in tables if t.num_rows]
        if not tables:
            return None
        out = pa.concat_tables(tables)
        return equal_fallback_rows(out) if self.method.fallback == "equal" else out


def equal_fallback_rows(table: pa.Table) -> pa.Table:
    """hcrmp-no-scm: lookups that were not delivered record the equal weights actually used."""
    import pyarrow as pa
    import pyarrow.compute as pc

    late = pc.not_equal(table.column("outcome"), "delivered")
    for name in COMPONENTS:
        col = table.column(name)
        idx = table.schema.get_field_index(name)
        table = table.set_column(idx, name, pc.if_else(late, pa.scalar(1.0 / 3.0, col.type), col))
    for name, value in (("source_sample", pa.scalar(-1, table.schema.field("source_sample").type)),
                        ("source_prompt_hash", pa.scalar(None, pa.string()))):
        idx = table.schema.get_field_index(name)
        table = table.set_column(idx, name, pc.if_else(late, value, table.column(name)))
    return table


def make_learner_env(spec: EnvSpec) -> gym.Env:
    """Build the wrapped env in the calling (worker) process, which then ends with its parent."""
    from hcrmp_data.rollout.worker import pin_env_threads
    from hcrmp_data.sim import make_env
    from hcrmp_data.workers import exit_with_parent

    exit_with_parent()
    pin_env_threads(1)
    density = spec.density if spec.density != "mixed" else "medium"
    kwargs: dict[str, Any] = {"max_agents": spec.max_agents}
    if spec.home is not None:  # SUMO's messages go under the run's --home, as every stage's do
        from hcrmp_data.paths import logs_dir, resolve_home

        kwargs["log_dir"] = str(logs_dir(resolve_home(spec.home)))
    return HintEnv(make_env(spec.scenario, density, **kwargs), spec)


def env_fns(specs: Sequence[EnvSpec]) -> list[Callable[[], gym.Env]]:
    """Picklable constructors, one per spec."""
    return [functools.partial(make_learner_env, s) for s in specs]


class SemanticReward(gym.vector.VectorWrapper):
    """vlm-reward: adds ``SEMANTIC_SCALE * (cos(text, positive) - cos(text, negative))`` per step.

    The text is ``hints.conditions.describe`` of the condition after the step (for an ending step,
    the final observation's, from ``final_info``). Embeddings are cached per condition key, so MiniLM
    runs once per distinct condition, in this (the parent) process.
    """

    def __init__(self, env: gym.vector.VectorEnv, embedder: str = "minilm") -> None:
        super().__init__(env)
        from hcrmp_data.kb.embedders import make_embedder
        from hcrmp_data.rl.methods import NEGATIVE_GOAL, POSITIVE_GOAL

        self._embedder = make_embedder(embedder)
        goals = self._embedder.embed([POSITIVE_GOAL, NEGATIVE_GOAL])
        self._goals = np.asarray(goals, np.float64)
        self._cache: dict[int, float] = {}

    @property
    def autoreset_mode(self) -> Any:
        return self.env.autoreset_mode

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Forwarded to the wrapped vector env (Gymnasium's VectorWrapper does not)."""
        return self.env.call(name, *args, **kwargs)

    def semantic(self, key: int) -> float:
        """The semantic reward of a condition key (cached)."""
        key = int(key)
        if key not in self._cache:
            from hcrmp_data.hints.conditions import Condition, describe
            from hcrmp_data.rl.methods import SEMANTIC_SCALE

            vec = np.asarray(self._embedder.embed([describe(Condition.from_key(key))])[0], np.float64)
            sims = self._goals @ vec
            self._cache[key] = float(SEMANTIC_SCALE * (sims[0] - sims[1]))
        return self._cache[key]

    def step(self, actions: Any):  # noqa: ANN201
        obs, reward, terminated, truncated, infos = self.env.step(actions)
        reward = np.asarray(reward, np.float64).copy()
        done = np.asarray(terminated) | np.asarray(truncated)
        final = infos.get("final_info", {})
        for i in range(len(reward)):
            source = final if done[i] else infos
            reward[i] += self.semantic(source["condition_key"][i])
        return obs, reward, terminated, truncated, infos


def make_worker_envs(fns: Sequence[Callable[[], gym.Env]], workers: int | None = None, semantic: str | None = None,
                     in_process: bool = False) -> gym.vector.VectorEnv:
    """One spawned process per env (libsumo), at most ``workers`` simulating at once (SAME_STEP autoreset).

    ``in_process`` (one env only) keeps the env in the calling process, which must itself be a spawned
    worker (a one-env run moves the learner there, ``rl.train_stage``): libsumo never runs in the parent.
    """
    n = len(fns)
    if in_process:
        import multiprocessing

        if n != 1 or multiprocessing.parent_process() is None:
            raise ConfigError("in_process envs: only one env, and only inside a spawned worker process")
        from gymnasium.vector import AutoresetMode

        sync: gym.vector.VectorEnv = gym.vector.SyncVectorEnv(list(fns), autoreset_mode=AutoresetMode.SAME_STEP)
        return SemanticReward(sync, semantic) if semantic is not None else sync
    workers = n if workers is None else int(workers)
    if workers < 1:
        raise ConfigError(f"--workers {workers}: need at least 1 worker process (libsumo never runs in the parent)")
    if workers > n:
        raise ConfigError(f"--workers {workers}: more workers than envs ({n}); each env is one SUMO process, "
                          f"so at most {n} can simulate at once: use --workers {n} or more envs (--envs)")
    from gymnasium.vector import AutoresetMode

    envs: gym.vector.VectorEnv = gym.vector.AsyncVectorEnv(
        list(fns), context="spawn", shared_memory=True, autoreset_mode=AutoresetMode.SAME_STEP,
        max_concurrency=None if workers == n else workers,
    )
    if semantic is not None:
        envs = SemanticReward(envs, semantic)
    return envs


__all__ = ["EnvSpec", "HintEnv", "HintSource", "SemanticReward", "env_fns",
           "equal_fallback_rows", "make_learner_env", "make_worker_envs"]
