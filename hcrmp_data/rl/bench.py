"""``hcrmp-data bench learn``: does a method learn to drive? Checkpoints beside policies that learn nothing.

For every cell (scenario x density) and training seed, each method trains with the train stage's
shared PPO config (``TrainConfig`` + ``DEFAULT_PPO``, ``--set`` overrides) and is evaluated on the
fixed, paired evaluation plans (``eval_stage.eval_seeds``); the ``scripted``, ``zero`` and ``brake``
reference policies (``sim.reference_policies``) drive the very same plans. Everything goes through
the stages' library functions, so each piece is a store artifact found again on a rerun:

    build-kb (once)  ->  per cell: rollout (scripted)  ->  gen-hints (surrogate)   [hint methods only]
    train (one checkpoint per method, cell, seed)  ->  eval (one artifact per cell, every checkpoint)

With ``--hint-rounds N`` a hint method trains N times per (cell, seed), each round from scratch:
round r + 1 replays round r's hints topped up with round r's training misses (``gen-hints --top-up``),
so the hints answer the conditions a learning policy meets, not only the scripted driver's, as the
paper's LLM, asked live, would. Only the last round is evaluated; every round's cost is counted.

A cell's hints come from that cell's own rollout (not from every selected cell's, as a pipeline
profile pools them), so a checkpoint's id does not depend on which other cells a run selects, and
``--cells`` subsets resume each other's trainings. ``--jobs`` runs independent train and eval tasks
side by side through the pipeline engines (each training still spawns its own env workers). The
reference rows are recomputed each run (a few seconds per cell and policy, in spawned workers).
"""

from __future__ import annotations

import dataclasses
import queue as queue_mod
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from multiprocessing.managers import SyncManager
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hcrmp_data.config import apply_overrides, deep_merge, from_dict, to_dict
from hcrmp_data.errors import ConfigError
from hcrmp_data.hints.config import HintsConfig
from hcrmp_data.names import DENSITIES, METRIC_NAMES, RATE_METRICS, SCENARIOS
from hcrmp_data.rl.config import DEFAULT_PPO, EvalConfig, TrainConfig
from hcrmp_data.rl.methods import get_method
from hcrmp_data.workers import exit_with_parent

# A benchmark cell has one density (never mixed).
ALL_CELLS: tuple[tuple[str, str], ...] = tuple((s, d) for s in SCENARIOS for d in DENSITIES)
DEFAULT_METHODS = ("ppo", "hcrmp")
RUN_KEYS = ("method", "scenario", "density", "steps", "seed", "iterations")  # set per run, never by --set
BENCH_DIR = ("bench", "learn")  # default --out under the home
ROLLOUT_SEED = 0  # the profiles' rollout and hints seeds
HINTS_SEED = 0


# ------------------------------------------------------------------------------------------- config


def parse_cells(items: Iterable[str]) -> tuple[tuple[str, str], ...]:
    """``overtaking/low,merging/low`` (comma-separated and/or repeated) -> cells; ``all`` and ``S/all``,
    ``all/D`` expand. Order: as given, duplicates dropped."""
    out: list[tuple[str, str]] = []
    for item in items:
        for text in (t.strip() for t in item.split(",")):
            if not text:
                continue
            if text == "all":
                wanted = list(ALL_CELLS)
            else:
                scenario, sep, density = text.partition("/")
                if not sep:
                    raise ConfigError(f"--cells {text!r}: write SCENARIO/DENSITY, e.g. --cells merging/low "
                                      "(or all, trilemma/all)")
                if scenario != "all" and scenario not in SCENARIOS:
                    raise ConfigError(f"--cells {text!r}: unknown scenario {scenario!r}; choose from all, "
                                      f"{', '.join(SCENARIOS)}")
                if density != "all" and density not in DENSITIES:
                    raise ConfigError(f"--cells {text!r}: unknown density {density!r}; choose from all, "
                                      f"{', '.join(DENSITIES)}")
                wanted = [(s, d) for s, d in ALL_CELLS if scenario in ("all", s) and density in ("all", d)]
            out.extend(c for c in wanted if c not in out)
    if not out:
        raise ConfigError("--cells: give at least one SCENARIO/DENSITY cell, e.g. --cells merging/low")
    return tuple(out)


def parse_names(items: Iterable[str], flag: str) -> tuple[str, ...]:
    """Comma-separated and/or repeated names, duplicates dropped."""
    out: list[str] = []
    for item in items:
        out.extend(n for n in (t.strip() for t in item.split(",")) if n and n not in out)
    if not out:
        raise ConfigError(f"{flag}: give at least one value")
    return tuple(out)


def parse_seeds(items: Iterable[str]) -> tuple[int, ...]:
    """``0,1,2`` (and/or repeated) -> training seeds."""
    names = parse_names(items, "--seeds")
    try:
        return tuple(int(n) for n in names)
    except ValueError:
        raise ConfigError(f"--seeds {','.join(names)}: give integers, e.g. --seeds 0,1,2") from None


def train_base(overrides: Sequence[str] = ()) -> TrainConfig:
    """The train config every run starts from: the stage's defaults, the profiles' ``scm.preseed = true``
    (the memory bank starts with the rollout-phase hints), then ``--set KEY=VALUE`` overrides."""
    for item in overrides:
        key = item.partition("=")[0].split(".")[0].strip()
        if key in RUN_KEYS:
            raise ConfigError(f"--set {item}: bench learn sets {key} per run; use --methods, --cells, --steps "
                              "and --seeds instead")
    data = to_dict(TrainConfig(scm={"preseed": True}))
    data = apply_overrides(data, overrides)
    return from_dict(TrainConfig, data, where="--set" if overrides else "train")


@dataclass(frozen=True)
class LearnBenchConfig:
    """What ``bench learn`` runs; the trainings' ids come from ``train`` and the per-run fields."""

    methods: tuple[str, ...] = DEFAULT_METHODS  # learned methods (rl.methods.METHODS)
    cells: tuple[tuple[str, str], ...] = ALL_CELLS  # (scenario, density) cells
    steps: int = 150_000  # env steps per training run (rounded up to whole PPO rollouts)
    seeds: tuple[int, ...] = (0,)  # training seeds
    episodes: int = 50  # paired evaluation episodes per checkpoint and per reference policy
    jobs: int = 2  # train/eval tasks (and reference workers) at once
    train: TrainConfig = field(default_factory=train_base)  # shared config of every run (ppo, scm, ...)
    kb_embedder: str = "minilm"  # the KB's embedder (the profiles': minilm; hash is fast, for tests)
    rollout_episodes: int = 10  # scripted rollout episodes per cell (the hints' conditions)
    hint_samples: int = 4  # surrogate samples per condition
    eval_workers: int = 2  # worker processes of each cell's evaluation (never changes the result)
    hint_rounds: int = 1  # training rounds of a hint method, each on the last one's hints + its misses (doc)

    def __post_init__(self) -> None:
        for name in self.methods:
            get_method(name)
        if not self.methods or not self.cells or not self.seeds:
            raise ConfigError("bench learn: give at least one method, cell and seed")
        for name, value in (("--steps", self.steps), ("--episodes", self.episodes), ("--jobs", self.jobs),
                            ("--rollout-episodes", self.rollout_episodes), ("--hint-samples", self.hint_samples),
                            ("eval_workers", self.eval_workers), ("--hint-rounds", self.hint_rounds)):
            if value < 1:
                raise ConfigError(f"{name}: must be >= 1, got {value}")
        if self.kb_embedder not in ("minilm", "hash"):
            raise ConfigError(f"--kb-embedder {self.kb_embedder!r}: choose minilm or hash")
        if self.train.iterations:
            raise ConfigError("bench learn trains one round per run (iterations = 0)")

    def run_config(self, method: str, cell: tuple[str, str], seed: int) -> TrainConfig:
        return dataclasses.replace(self.train, method=method, scenario=cell[0], density=cell[1], steps=self.steps,
                                   seed=seed)

    def eval_config(self) -> EvalConfig:
        return EvalConfig(episodes=self.episodes)

    def hints_config(self, retrieval: bool) -> HintsConfig:
        """The surrogate hints of a cell and of their top-ups."""
        return HintsConfig(samples=self.hint_samples, seed=HINTS_SEED, retrieval=retrieval)

    def rounds(self, method: str) -> int:
        return self.hint_rounds if get_method(method).needs_hints else 1

    def to_json(self) -> dict[str, Any]:
        base = {k: v for k, v in to_dict(self.train).items() if k not in RUN_KEYS}
        return {"methods": list(self.methods), "cells": [f"{s}/{d}" for s, d in self.cells], "steps": self.steps,
                "seeds": list(self.seeds), "episodes": self.episodes, "jobs": self.jobs,
                "kb_embedder": self.kb_embedder, "rollout_episodes": self.rollout_episodes,
                "hint_samples": self.hint_samples, "eval_workers": self.eval_workers,
                "hint_rounds": self.hint_rounds, "train": base,
                "ppo": deep_merge(DEFAULT_PPO, self.train.ppo), "eval": dataclasses.asdict(self.eval_config())}


class LearnProgress(Protocol):
    """What the benchmark tells a display: a phase starts (its total and unit), work advances, a note."""

    def phase(self, name: str, total: int, unit: str) -> None: ...

    def advance(self, n: int) -> None: ...

    def note(self, text: str) -> None: ...


class _Silent:
    def phase(self, name: str, total: int, unit: str) -> None:
        return None

    def advance(self, n: int) -> None:
        return None

    def note(self, text: str) -> None:
        return None


# ------------------------------------------------------------------------------------------- inputs


@dataclass
class Inputs:
    """The hints side's artifacts: the KB, each cell's rollout, each (cell, retrieval)'s hints."""

    kb: str | None = None
    rollouts: dict[tuple[str, str], str] = field(default_factory=dict)
    hints: dict[tuple[tuple[str, str], bool], str] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"kb": self.kb, "rollouts": {f"{s}/{d}": i for (s, d), i in self.rollouts.items()},
                "hints": {f"{s}/{d}" + ("" if r else "/no-retrieval"): i for ((s, d), r), i in self.hints.items()}}


def _retrieval(method: Any) -> bool:
    return method.retrieval is not False  # as the pipeline runner picks a method's hints


def prepare_inputs(home: str | Path, config: LearnBenchConfig, progress: LearnProgress) -> Inputs:
    """Build (or find) the KB, the cells' scripted rollouts and their surrogate hints, as the profiles do."""
    wanted = sorted({_retrieval(get_method(m)) for m in config.methods if get_method(m).needs_hints})
    inputs = Inputs()
    if not wanted:
        return inputs
    from hcrmp_data.hints.gen import gen_hints
    from hcrmp_data.kb.build import KbBuildConfig, build_kb
    from hcrmp_data.pipelines.config import project_root
    from hcrmp_data.rollout import build_rollout
    from hcrmp_data.rollout.config import RolloutConfig

    progress.phase("inputs", int(True in wanted) + len(config.cells) * (1 + len(wanted)), "artifact")
    if True in wanted:
        kb = build_kb(home, KbBuildConfig(corpus=str(project_root() / "kb"), embedder=config.kb_embedder))
        inputs.kb = kb.artifact.id
        progress.advance(1)
    for cell in config.cells:
        rollout = build_rollout(home, RolloutConfig(scenario=cell[0], density=cell[1], episodes=config.rollout_episodes,
                                                    seed=ROLLOUT_SEED, policy="scripted",
                                                    hint_period=config.train.hint_period, workers=2))
        inputs.rollouts[cell] = rollout.artifact.id
        progress.advance(1)
        for retrieval in wanted:
            hints = gen_hints(home, config.hints_config(retrieval), conditions=[rollout.artifact.id],
                              kb=inputs.kb if retrieval else None)
            inputs.hints[(cell, retrieval)] = hints.artifact.id
            progress.advance(1)
    return inputs


# ----------------------------------------------------------------------------------- train and eval


@dataclass(frozen=True)
class TopUp:
    """How a hint method's later rounds top up its hints: the cell's hints config and KB."""

    config: HintsConfig
    kb: str | None


@dataclass(frozen=True)
class Run:
    """One (method, cell, seed): its config, its first round's hints, its rounds and env steps once rounded."""

    method: str
    cell: tuple[str, str]
    seed: int
    train: TrainConfig
    hints: str | None
    round_steps: int  # env steps of one round
    rounds: int
    top_up: TopUp | None
    n_envs: int

    @property
    def total_steps(self) -> int:
        return self.round_steps * self.rounds


@dataclass(frozen=True)
class Trained:
    """What a run's rounds left: every round's checkpoint and the hints it replayed, the last one evaluated."""

    checkpoints: tuple[str, ...]
    hints: tuple[str | None, ...]
    created: bool  # whether the last round's checkpoint was built by this task


def train_rounds_task(home: str, run: Run, progress: StepFeed | None) -> Trained:
    """A run's training rounds (an engine task): round r + 1 on round r's hints topped up with its misses."""
    from hcrmp_data.hints.gen import gen_hints
    from hcrmp_data.rl.train_stage import train_checkpoint

    checkpoints: list[str] = []
    hints: list[str | None] = []
    created = False
    for r in range(run.rounds):
        replay = run.hints
        if r:
            assert run.top_up is not None
            replay = gen_hints(home, run.top_up.config, kb=run.top_up.kb, top_up=[checkpoints[-1]],
                               base_hints=hints[-1]).artifact.id
        feed = progress.shifted(r * run.round_steps) if progress is not None else None
        result = train_checkpoint(home, run.train, replay, progress=feed)
        checkpoints.append(result.artifact.id)
        hints.append(replay)
        created = result.created
    return Trained(tuple(checkpoints), tuple(hints), created)


def check_ppo(config: LearnBenchConfig) -> None:
    """Resolve each method's PPO config once, so a bad ``--set ppo.KEY`` fails before anything is built."""
    from hcrmp_data.rl.train_stage import resolve_ppo

    for name in config.methods:
        resolve_ppo(config.run_config(name, config.cells[0], config.seeds[0]), get_method(name))


def plan_runs(config: LearnBenchConfig, inputs: Inputs) -> list[Run]:
    """Every (cell, method, seed) run, validated (PPO keys, hints) before anything trains."""
    from hcrmp_data.rl.train_stage import resolve_ppo

    runs = []
    for cell in config.cells:
        for name in config.methods:
            method = get_method(name)
            for seed in config.seeds:
                train = config.run_config(name, cell, seed)
                ppo = resolve_ppo(train, method)
                hints = inputs.hints[(cell, _retrieval(method))] if method.needs_hints else None
                top_up = TopUp(config.hints_config(_retrieval(method)), inputs.kb if _retrieval(method) else None) \
                    if method.needs_hints else None
                runs.append(Run(name, cell, seed, train, hints, ppo.n_updates * ppo.batch_size, config.rounds(name),
                                top_up, ppo.n_envs))
    return runs


class StepFeed:
    """``train_checkpoint``'s per-update callback as ``(run index, env steps so far)`` on a queue.

    Picklable (a Manager queue proxy crosses into pool workers), so a concurrent engine's trainings
    still move the progress bar; inline, ``sink`` is any object with ``put``. ``offset``: the env
    steps of the run's earlier rounds.
    """

    def __init__(self, sink: Any, index: int, offset: int = 0) -> None:
        self.sink = sink
        self.index = index
        self.offset = offset

    def shifted(self, offset: int) -> StepFeed:
        return StepFeed(self.sink, self.index, offset)

    def __call__(self, row: Any, shares: dict[str, float]) -> None:
        self.sink.put((self.index, self.offset + int(row.env_steps)))


class _DirectSink:
    def __init__(self, handler: Any) -> None:
        self.handler = handler

    def put(self, item: tuple[int, int]) -> None:
        self.handler(*item)


def train_and_evaluate(home: str | Path, config: LearnBenchConfig, runs: Sequence[Run],
                       progress: LearnProgress) -> tuple[list[Trained], dict[tuple[str, str], str]]:
    """Each run's rounds (in ``runs`` order) and eval id per cell; a cell's eval starts once its runs end."""
    from hcrmp_data.pipelines.engines import EngineOptions
    from hcrmp_data.pipelines.runner import eval_task

    engine = EngineOptions("local", config.jobs).make()
    done_steps = [0] * len(runs)

    def advance(index: int, env_steps: int) -> None:
        delta = min(env_steps, runs[index].total_steps) - done_steps[index]
        if delta > 0:
            done_steps[index] += delta
            progress.advance(delta)

    manager = None
    if engine.inline:
        sink: Any = _DirectSink(advance)
    else:
        manager = SyncManager(ctx=get_context("spawn"))
        manager.start(exit_with_parent)
        sink = manager.Queue()

    def drain() -> None:
        if manager is None:
            return
        while True:
            try:
                advance(*sink.get_nowait())
            except queue_mod.Empty:
                return

    progress.phase("train + eval", sum(r.total_steps for r in runs), "step")
    trained: list[Trained | None] = [None] * len(runs)
    evals: dict[tuple[str, str], str] = {}
    left = {cell: sum(r.cell == cell for r in runs) for cell in config.cells}
    pending: dict[Future[Any], tuple[str, Any]] = {}
    try:
        for i, run in enumerate(runs):
            future = engine.submit(train_rounds_task, str(home), run, StepFeed(sink, i), cpus=run.n_envs)
            pending[future] = ("train", i)
        while pending:
            finished, _ = wait(list(pending), timeout=0.5, return_when=FIRST_COMPLETED)
            drain()
            for future in [f for f in pending if f in finished]:  # submission order: notes read in plan order
                kind, item = pending.pop(future)
                if kind == "eval":
                    artifact_id, created = future.result()
                    evals[item] = artifact_id
                    progress.note(f"eval {item[0]}/{item[1]}: {'built' if created else 'found'} {artifact_id}")
                    continue
                run = runs[item]
                done = trained[item] = future.result()
                advance(item, run.total_steps)
                rounds = f" ({run.rounds} rounds)" if run.rounds > 1 else ""
                progress.note(f"train {run.method} {run.cell[0]}/{run.cell[1]} seed {run.seed}{rounds}: "
                              f"{'built' if done.created else 'found'} {done.checkpoints[-1]}")
                left[run.cell] -= 1
                if not left[run.cell]:
                    refs = sorted(t.checkpoints[-1] for r, t in zip(runs, trained, strict=True)
                                  if r.cell == run.cell and t is not None)
                    eval_future = engine.submit(eval_task, str(home), refs, config.eval_config(),
                                                config.eval_workers, [], cpus=config.eval_workers)
                    pending[eval_future] = ("eval", run.cell)
    finally:
        engine.close()
        if manager is not None:
            manager.shutdown()
    return [t for t in trained if t is not None], evals


def learned_rows(home: str | Path, config: LearnBenchConfig, runs: Sequence[Run], trained: Sequence[Trained],
                 evals: dict[tuple[str, str], str]) -> list[dict[str, Any]]:
    """One row per (cell, method): the eval's metrics (SR, CR in %), per-seed SR, training cost.

    ``env_steps`` are the evaluated (last-round) policies'; ``wall_s`` and ``env_steps_all_rounds``
    count every round."""
    from hcrmp_data.store import Store

    store = Store(home)
    rows = []
    for cell in config.cells:
        ev = store.open(evals[cell])
        metrics = {r["method"]: r for r in ev.summary.get("metrics", [])}
        episodes = ev.table("episodes", columns=["method", "train_seed", "SR"]).to_pylist()
        for name in config.methods:
            mine = [t for r, t in zip(runs, trained, strict=True) if r.cell == cell and r.method == name]
            summaries = [store.open(t.checkpoints[-1]).summary for t in mine]
            every = [store.open(c).summary for t in mine for c in t.checkpoints]
            m = metrics[name]
            by_seed = {}
            for seed in config.seeds:
                values = [e["SR"] for e in episodes if e["method"] == name and e["train_seed"] == seed]
                by_seed[str(seed)] = 100.0 * float(np.mean(values)) if values else None
            row: dict[str, Any] = {
                "method": name, "kind": "learned", "scenario": cell[0], "density": cell[1],
                "seeds": list(config.seeds), "episodes": int(m["episodes"]),
                **{k: m[k] for k in ("SR", "SR_lo", "SR_hi", "CR", "CR_lo", "CR_hi")},
                **{k: m[k] for k in METRIC_NAMES if k not in RATE_METRICS},
                "SR_by_seed": by_seed,
                "env_steps": sum(int(s.get("env_steps") or 0) for s in summaries),
                "wall_s": float(sum(float(s.get("wall_s") or 0.0) for s in every)),
                "checkpoints": [t.checkpoints[-1] for t in mine], "eval": ev.id,
                "hint_rounds": config.rounds(name),
                "env_steps_all_rounds": sum(int(s.get("env_steps") or 0) for s in every),
                "hints": [t.hints[-1] for t in mine],
                "earlier_rounds": [list(t.checkpoints[:-1]) for t in mine],
            }
            rows.append(row)
    return rows


# ------------------------------------------------------------------------------------------- references


def reference_rows(home: str | Path, config: LearnBenchConfig, progress: LearnProgress) -> list[dict[str, Any]]:
    """The scripted, zero and brake rows of every cell, on the evaluation's own plans."""
    from hcrmp_data.paths import logs_dir, resolve_home
    from hcrmp_data.rl.eval_stage import eval_seeds
    from hcrmp_data.rl.stats import bootstrap_ci
    from hcrmp_data.seeding import derive_seed
    from hcrmp_data.sim.reference_policies import REFERENCE_POLICIES, ReferenceTask, run_references

    log_dir = str(logs_dir(resolve_home(home)))
    tasks = [ReferenceTask(s, d, policy, tuple(eval_seeds(s, d, config.episodes)), log_dir)
             for s, d in config.cells for policy in REFERENCE_POLICIES]
    progress.phase("references", len(tasks), "task")
    results = run_references(tasks, config.jobs, progress=lambda task: progress.advance(1))
    ev = config.eval_config()
    rows = []
    for task, result in zip(tasks, results, strict=True):
        episodes = result["episodes"]
        row: dict[str, Any] = {"method": task.policy, "kind": "reference", "scenario": task.scenario,
                               "density": task.density, "seeds": [], "episodes": len(episodes)}
        for name in METRIC_NAMES:
            scale = 100.0 if name in RATE_METRICS else 1.0
            values = np.array([[scale * e[name] for e in episodes]])
            mean, lo, hi = bootstrap_ci(values, ev.bootstrap, ev.confidence,
                                        derive_seed(0, "bootstrap", task.policy, name))
            row[name] = mean
            if name in RATE_METRICS:
                row.update({f"{name}_lo": lo, f"{name}_hi": hi})
        row.update(env_steps=0, wall_s=float(result["wall_s"]),
                   eval_steps=int(sum(e["steps"] for e in episodes)))
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------------------- the whole


@dataclass
class LearnBenchResult:
    """The JSON document and the curve tables the report draws."""

    document: dict[str, Any]
    curves: dict[tuple[str, str], list[tuple[str, int, list[dict[str, Any]]]]]  # cell -> (method, seed, rows)


def run_learn_bench(home: str | Path, config: LearnBenchConfig,
                    progress: LearnProgress | None = None) -> LearnBenchResult:
    """Train, evaluate and compare (module doc); the document of ``bench learn --json``."""
    from hcrmp_data.rl.bench_report import evaluate_floors
    from hcrmp_data.store import Store

    t0 = time.perf_counter()
    progress = progress or _Silent()
    home = Path(home).resolve()
    check_ppo(config)
    inputs = prepare_inputs(home, config, progress)
    runs = plan_runs(config, inputs)
    trained, evals = train_and_evaluate(home, config, runs, progress)
    learned = learned_rows(home, config, runs, trained, evals)
    references = reference_rows(home, config, progress)
    rows = []
    for cell in config.cells:
        rows += [r for r in learned if (r["scenario"], r["density"]) == cell]
        rows += [r for r in references if (r["scenario"], r["density"]) == cell]
    store = Store(home)
    curves: dict[tuple[str, str], list[tuple[str, int, list[dict[str, Any]]]]] = {c: [] for c in config.cells}
    for run, done in zip(runs, trained, strict=True):
        table = store.open(done.checkpoints[-1]).table("curve")
        wanted = [c for c in ("update", "env_steps", "mean_return", "share_success", "share_collision")
                  if c in table.column_names]
        curves[run.cell].append((run.method, run.seed, table.select(wanted).to_pylist()))
    document = {"rows": rows, "floors": evaluate_floors(rows), "wall_s": time.perf_counter() - t0,
                "config": config.to_json(), "inputs": inputs.to_json(), "home": str(home)}
    return LearnBenchResult(document, curves)


__all__ = ["ALL_CELLS", "DEFAULT_METHODS", "LearnBenchConfig", "LearnBenchResult", "LearnProgress", "parse_cells",
           "parse_names", "parse_seeds", "run_learn_bench", "train_base"]
