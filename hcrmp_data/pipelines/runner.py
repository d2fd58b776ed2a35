"""The stage runner: a profile's stages in order, each one a store artifact.

A stage whose artifact already exists returns it at once (``Store.build`` finds the id), so a rerun
skips finished stages; a killed run leaves the unfinished stage's temp directory, which the next run
resumes. The stages call the areas' library functions (``build_kb``, ``build_rollout``,
``gen_hints``), never their CLIs.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from hcrmp_data.errors import ConfigError
from hcrmp_data.pipelines.config import Profile
from hcrmp_data.pipelines.engines import Engine, InlineEngine

if TYPE_CHECKING:
    from hcrmp_data.rl.config import EvalConfig, TrainConfig
    from hcrmp_data.store import Artifact


@dataclass(frozen=True)
class StageRun:
    """One stage's outcome: its artifact, whether this run built it, and how long the stage took."""

    stage: str  # e.g. "build-kb", "rollout/trilemma/medium", "gen-hints", "report"
    artifact: Artifact
    created: bool
    seconds: float


@dataclass
class PipelineResult:
    """Every stage's artifact, the report artifact and its Markdown file."""

    profile: str
    runs: list[StageRun] = field(default_factory=list)

    @property
    def artifacts(self) -> dict[str, str]:
        return {run.stage: run.artifact.id for run in self.runs}

    @property
    def report(self) -> Artifact | None:
        found = [r.artifact for r in self.runs if r.stage == "report"]
        return found[0] if found else None

    def to_json(self) -> dict[str, Any]:
        from hcrmp_data.pipelines.report import REPORT_FILE

        last = self.report or self.runs[-1].artifact
        return {"artifact": last.id, "path": str(last.path),
                "report": str(last.path / REPORT_FILE) if self.report is not None else None,
                "artifacts": self.artifacts}


class Progress(Protocol):
    """What the runner tells a display: a stage starts (returns a per-item callback or None), a stage ends."""

    def start(self, index: int, total: int, stage: str, items: int | None) -> Callable[[int], None] | None: ...

    def done(self, run: StageRun) -> None: ...


class _Silent:
    def start(self, index: int, total: int, stage: str, items: int | None) -> Callable[[int], None] | None:
        return None

    def done(self, run: StageRun) -> None:
        return None


@dataclass(frozen=True)
class Shard:
    """``--shard i/n``: this machine's part of a profile, by training cell (1-based ``index``).

    A shard builds the shared, cheap stages (build-kb, rollouts, hints) like every other shard (same
    ids, so copies merge), then train, top-up and eval of the training cells ``index, index + n, ...``
    (counted from 1 in ``[train]`` order); a cell's eval needs all its checkpoints, so a cell never
    spans shards. The report is left to a plain run on the merged store (``hcrmp-data merge``).
    """

    index: int
    count: int

    def __post_init__(self) -> None:
        if not 1 <= self.index <= self.count:
            raise ConfigError(f"--shard {self.index}/{self.count}: use i/n with 1 <= i <= n, e.g. --shard 1/4")

    @classmethod
    def parse(cls, text: str) -> Shard:
        index, sep, count = text.partition("/")
        if not sep or not index.strip().isdigit() or not count.strip().isdigit():
            raise ConfigError(f"--shard {text!r}: write i/n, e.g. --shard 2/4 for the second of four machines")
        return cls(int(index), int(count))

    def owns(self, profile: Profile, cell: tuple[str, str]) -> bool:
        return profile.train.cells().index(cell) % self.count == self.index - 1


def plan(profile: Profile, shard: Shard | None = None) -> list[tuple[str, int | None]]:
    """(stage name, items for a progress bar) in run order: one entry per artifact the profile builds."""
    mine = (lambda cell: True) if shard is None else (lambda cell: shard.owns(profile, cell))
    out: list[tuple[str, int | None]] = []
    for stage in profile.pipeline.stages:
        if stage == "rollout":
            out.extend((f"rollout/{c.scenario}/{c.density}", c.episodes) for c in profile.rollout.cells())
        elif stage == "gen-hints":
            out.extend((v.stage, None) for v in profile.hint_variants())
        elif stage == "train":
            out.extend((name, t.steps) for name, t, _ in profile.train_runs() if mine((t.scenario, t.density)))
        elif stage == "top-up":
            out.extend((name, None) for name, cell, _ in profile.top_up_stages() if mine(cell))
        elif stage == "eval":
            out.extend((name, None) for name, cell, _ in profile.eval_stages() if mine(cell))
        elif stage == "report" and shard is not None:
            continue  # a plain run on the merged store writes it
        else:
            out.append((stage, None))
    return out


def run_profile(home: str | Path, profile: Profile, progress: Progress | None = None,
                engine: Engine | None = None, shard: Shard | None = None) -> PipelineResult:
    """Run (or find) every stage of ``profile`` under ``home``; returns their artifacts in plan order.

    build-kb, rollouts, hints, top-ups and the report run here; train and eval tasks go to ``engine``
    (default: here, one after another). A concurrent engine gets every training run at once, then
    each cell's eval as soon as that cell's checkpoints (and top-ups) are done.
    """
    from hcrmp_data.hints.gen import gen_hints
    from hcrmp_data.kb.build import build_kb
    from hcrmp_data.pipelines.report import build_report
    from hcrmp_data.rl.methods import get_method
    from hcrmp_data.rl.train_stage import resolve_ppo
    from hcrmp_data.rollout import build_rollout
    from hcrmp_data.store import Store

    home = Path(home).resolve()
    store = Store(home)
    progress = progress or _Silent()
    engine = engine or InlineEngine()
    steps = plan(profile, shard)
    order = {stage: i for i, (stage, _) in enumerate(steps)}
    finished: dict[str, StageRun] = {}
    pending: dict[str, tuple[Future[tuple[str, bool]], float]] = {}
    cells = iter(profile.rollout.cells())
    variants = {v.stage: v for v in profile.hint_variants()}
    runs = {name: (t, rate) for name, t, rate in profile.train_runs()}
    top_ups = {name: (cell, variant) for name, cell, variant in profile.top_up_stages()}
    evals = {name: (cell, rate) for name, cell, rate in profile.eval_stages()}
    kb_id: str | None = None
    rollouts: list[str] = []  # in profile order
    hints: dict[tuple[bool, float | None], str] = {}  # (retrieval, sweep rate) -> hints artifact id
    trained: dict[tuple[str, str], list[tuple[str, str, float | None]]] = {}  # cell -> (stage, hints key, rate)
    replay: dict[tuple[tuple[str, str], float | None], list[str]] = {}  # (cell, rate) -> topped-up hints ids

    def record(stage: str, artifact: Artifact, created: bool, t0: float) -> StageRun:
        run = StageRun(stage, artifact, created, time.perf_counter() - t0)
        finished[stage] = run
        progress.done(run)
        return run

    def wait(stage: str) -> StageRun:
        if stage not in finished:
            future, t0 = pending.pop(stage)
            artifact_id, created = future.result()
            record(stage, store.open(artifact_id), created, t0)
        return finished[stage]

    try:
        for index, (stage, items) in enumerate(steps, start=1):
            tick = progress.start(index, len(steps), stage, items if engine.inline else None)
            t0 = time.perf_counter()
            if stage == "build-kb":
                built = build_kb(home, profile.kb)
                kb_id = record(stage, built.artifact, built.created, t0).artifact.id
            elif stage.startswith("rollout/"):
                rolled = build_rollout(home, next(cells), progress=tick)
                rollouts.append(record(stage, rolled.artifact, rolled.created, t0).artifact.id)
            elif stage.startswith("gen-hints"):
                variant = variants[stage]
                generated = gen_hints(home, variant.config, conditions=rollouts, kb=kb_id, progress=tick)
                hints[(variant.config.retrieval, variant.rate)] = record(
                    stage, generated.artifact, generated.created, t0).artifact.id
            elif stage.startswith("train/"):
                train, rate = runs[stage]
                method = get_method(train.method)
                key = (method.retrieval is not False, rate)
                ref = hints[key] if method.needs_hints else None
                cpus = profile.train.workers or resolve_ppo(train, method).n_envs  # one core per env process
                pending[stage] = (engine.submit(train_task, str(home), train, ref, profile.train.workers,
                                                _steps_tick(tick) if tick else None, cpus=cpus), t0)
                trained.setdefault((train.scenario, train.density), []).append(
                    (stage, hints[key] if method.needs_hints else "", rate))
                if engine.inline:
                    wait(stage)
            elif stage.startswith("top-up/"):
                cell, variant = top_ups[stage]
                base = hints[(variant.config.retrieval, variant.rate)]
                sources = sorted(wait(name).artifact.id for name, used, rate in trained[cell]
                                 if used == base and rate == variant.rate)
                if not any(store.open(ref).table("misses").num_rows for ref in sources):
                    record(stage, store.open(base), False, t0)  # nothing was missed: the hints stand as they are
                    continue
                topped = gen_hints(home, variant.config, kb=kb_id, top_up=sources, base_hints=base)
                record(stage, topped.artifact, topped.created, t0)
                replay.setdefault((cell, variant.rate), []).append(topped.artifact.id)
            elif stage.startswith("eval/"):
                cell, rate = evals[stage]
                refs = [wait(name).artifact.id for name, _, r in trained[cell] if r is None or r == rate]
                pending[stage] = (engine.submit(eval_task, str(home), refs, profile.eval.config(),
                                                profile.eval.workers, replay.get((cell, rate), []),
                                                cpus=profile.eval.workers), t0)
                if engine.inline:
                    wait(stage)
            elif stage == "report":
                for name in list(pending):
                    wait(name)
                inputs = {name: finished[name].artifact.id for name in sorted(finished, key=order.__getitem__)}
                artifact, created = build_report(home, profile, inputs)
                record(stage, artifact, created, t0)
            else:  # plan() only yields the stages above
                raise AssertionError(f"unplanned stage {stage}")
        for name in list(pending):
            wait(name)
    finally:
        engine.close()
    result = PipelineResult(profile.name)
    result.runs.extend(sorted(finished.values(), key=lambda r: order[r.stage]))
    return result


def train_task(home: str, train: TrainConfig, hints: str | None, workers: int | None,
               progress: Callable[[Any, dict[str, float]], None] | None) -> tuple[str, bool]:
    """One training run (an engine task): the checkpoint's id and whether this task built it."""
    from hcrmp_data.rl.train_stage import train_checkpoint

    result = train_checkpoint(home, train, hints, workers=workers, progress=progress)
    return result.artifact.id, result.created


def eval_task(home: str, refs: list[str], config: EvalConfig, workers: int,
              replay: list[str]) -> tuple[str, bool]:
    """One cell's evaluation (an engine task): the eval artifact's id and whether this task built it."""
    from hcrmp_data.rl.eval_stage import evaluate_checkpoints

    result = evaluate_checkpoints(home, refs, config, workers=workers, replay_hints=replay)
    return result.artifact.id, result.created


def _steps_tick(tick: Callable[[int], None]) -> Callable[[Any, dict[str, float]], None]:
    """train_checkpoint's per-update callback as a progress bar's ``update(n)`` in env steps."""
    done = [0]

    def on_update(row: Any, shares: dict[str, float]) -> None:
        tick(int(row.env_steps) - done[0])
        done[0] = int(row.env_steps)

    return on_update
