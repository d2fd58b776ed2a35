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
    """(stage name, items for a progress bar) in run order; the rollout stage is one entry per cell."""
    out: list[tuple[str, int | None]] = []
    for stage in profile.pipeline.stages:
        if stage == "rollout":
            out.extend((f"rollout/{c.scenario}/{c.density}", c.episodes) for c in profile.rollout.cells())
        else:
            out.append((stage, None))
    return out


def run_profile(home: str | Path, profile: Profile, progress: Progress | None = None) -> PipelineResult:
    """Run (or find) every stage of ``profile`` under ``home``; returns their artifacts."""
    from hcrmp_data.hints.gen import gen_hints
    from hcrmp_data.kb.build import build_kb
    from hcrmp_data.pipelines.report import build_report
    from hcrmp_data.rollout import build_rollout

    home = Path(home)
    progress = progress or _Silent()
    steps = plan(profile)
    result = PipelineResult(profile.name)
    cells = iter(profile.rollout.cells())
    kb_id: str | None = None
    rollouts: list[str] = []
    hints_id: str | None = None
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
        elif stage == "gen-hints":
            generated = gen_hints(home, profile.hints, conditions=rollouts, kb=kb_id, progress=tick)
            artifact, created = generated.artifact, generated.created
            hints_id = artifact.id
        elif stage == "report":
            artifact, created = build_report(home, profile, kb=kb_id, rollouts=rollouts, hints=hints_id)
        else:  # plan() only yields the stages above
            raise AssertionError(f"unplanned stage {stage}")
        run = StageRun(stage, artifact, created, time.perf_counter() - t0)
        result.runs.append(run)
        progress.done(run)
    return result
