"""The stage runner: a profile's stages in order, each one a store artifact.

A stage whose artifact already exists returns it at once (``Store.build`` finds the id), so a rerun
skips finished stages; a killed run leaves the unfinished stage's temp directory, which the next run
resumes. The stages call the areas' library functions (``build_kb``, ``build_rollout``,
``gen_hints``), never their CLIs.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from hcrmp_data.pipelines.config import Profile

if TYPE_CHECKING:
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


def plan(profile: Profile) -> list[tuple[str, int | None]]:
    """(stage name, items for a progress bar) in run order: one entry per artifact the profile builds."""
    out: list[tuple[str, int | None]] = []
    for stage in profile.pipeline.stages:
        if stage == "rollout":
            out.extend((f"rollout/{c.scenario}/{c.density}", c.episodes) for c in profile.rollout.cells())
        elif stage == "gen-hints":
            out.extend((v.stage, None) for v in profile.hint_variants())
        elif stage == "train":
            out.extend((name, t.steps) for name, t, _ in profile.train_runs())
        elif stage == "eval":
            out.extend((name, None) for name, _, _ in profile.eval_stages())
        else:
            out.append((stage, None))
    return out


def run_profile(home: str | Path, profile: Profile, progress: Progress | None = None) -> PipelineResult:
    """Run (or find) every stage of ``profile`` under ``home``; returns their artifacts."""
    from hcrmp_data.hints.gen import gen_hints
    from hcrmp_data.kb.build import build_kb
    from hcrmp_data.pipelines.report import build_report
    from hcrmp_data.rl.methods import get_method
    from hcrmp_data.rl.stage import evaluate_checkpoints, train_checkpoint
    from hcrmp_data.rollout import build_rollout

    home = Path(home)
    progress = progress or _Silent()
    steps = plan(profile)
    result = PipelineResult(profile.name)
    cells = iter(profile.rollout.cells())
    variants = {v.stage: v for v in profile.hint_variants()}
    runs = {name: (t, rate) for name, t, rate in profile.train_runs()}
    evals = {name: (cell, rate) for name, cell, rate in profile.eval_stages()}
    kb_id: str | None = None
    rollouts: list[str] = []  # in profile order
    hints: dict[tuple[bool, float | None], str] = {}  # (retrieval, sweep rate) -> hints artifact id
    checkpoints: dict[tuple[str, str], list[tuple[str, float | None]]] = {}  # cell -> (id, rate or None)
    for index, (stage, items) in enumerate(steps, start=1):
        tick = progress.start(index, len(steps), stage, items)
        t0 = time.perf_counter()
        if stage == "build-kb":
            built = build_kb(home, profile.kb)
            artifact, created = built.artifact, built.created
            kb_id = artifact.id
        elif stage.startswith("rollout/"):
            rolled = build_rollout(home, next(cells), progress=tick)
            artifact, created = rolled.artifact, rolled.created
            rollouts.append(artifact.id)
        elif stage.startswith("gen-hints"):
            variant = variants[stage]
            generated = gen_hints(home, variant.config, conditions=rollouts, kb=kb_id, progress=tick)
            artifact, created = generated.artifact, generated.created
            hints[(variant.config.retrieval, variant.rate)] = artifact.id
        elif stage.startswith("train/"):
            train, rate = runs[stage]
            method = get_method(train.method)
            ref = hints[(method.retrieval is not False, rate)] if method.needs_hints else None
            trained = train_checkpoint(home, train, ref, workers=profile.train.workers,
                                       progress=_steps_tick(tick) if tick else None)
            artifact, created = trained.artifact, trained.created
            checkpoints.setdefault((train.scenario, train.density), []).append((artifact.id, rate))
        elif stage.startswith("eval/"):
            cell, rate = evals[stage]
            refs = [aid for aid, r in checkpoints[cell] if r is None or r == rate]  # rate-free baselines in each
            evaluated = evaluate_checkpoints(home, refs, profile.eval.config(), workers=profile.eval.workers)
            artifact, created = evaluated.artifact, evaluated.created
        elif stage == "report":
            artifact, created = build_report(home, profile, result.artifacts)
        else:  # plan() only yields the stages above
            raise AssertionError(f"unplanned stage {stage}")
        run = StageRun(stage, artifact, created, time.perf_counter() - t0)
        result.runs.append(run)
        progress.done(run)
    return result


def _steps_tick(tick: Callable[[int], None]) -> Callable[[Any, dict[str, float]], None]:
    """train_checkpoint's per-update callback as a progress bar's ``update(n)`` in env steps."""
    done = [0]

    def on_update(row: Any, shares: dict[str, float]) -> None:
        tick(int(row.env_steps) - done[0])
        done[0] = int(row.env_steps)

    return on_update
