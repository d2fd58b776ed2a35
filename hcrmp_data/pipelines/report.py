"""The report stage: a Markdown report whose every number is read from the pipeline's artifacts.

It writes a ``report`` artifact (inputs: the KB, every rollout, the hints, checkpoints and evals)
holding ``report.md``, ``tables.json`` (the same numbers, machine-readable) and ``figures/*.png``:
the paper's Table 1 (SR/CR by method x condition x density), Table 2 (the seven metrics in the
safety-critical conditions), Table 3 (the ablation), learning curves and evaluation return
distributions (the paper's Figure 4), the Semantic Cache's outcome shares, hint coverage, and
bird's-eye renders. A table whose stage did not run is left out and said so, never filled otherwise.

This module picks each section's artifacts and puts the sections in order; ``report_rows`` reads the
numbers, ``report_tables`` and ``paper_results`` write the Markdown (the latter beside the paper's
published numbers), ``report_figures`` draws the figures.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.config import finite_json
from hcrmp_data.pipelines.config import Profile, rate_tag
from hcrmp_data.pipelines.paper_results import (
    PAPER_FILE,
    _eval_markdown,
    _paper_markdown,
    claim_rows,
    load_paper_results,
    paper_bytes,
    reflection_rounds,
    with_paper,
)
from hcrmp_data.pipelines.report_figures import curves_png, returns_png, sweep_png, weights_png
from hcrmp_data.pipelines.report_rows import eval_rows, hint_rows, rollout_rows, scm_rows, top_up_rows
from hcrmp_data.pipelines.report_tables import (
    hints_markdown,
    kb_markdown,
    md_table,
    rollouts_markdown,
    sweep_markdown,
    top_up_markdown,
    verdicts_markdown,
)
from hcrmp_data.pipelines.verdicts import EPISODE_COLUMNS, collect_runs, verdict_rows

if TYPE_CHECKING:
    from hcrmp_data.store import Artifact

REPORT_KIND = "report"
FORMAT_VERSION = 1  # report.md + tables.json + figures/
IMPL_VERSION = 5  # bump when the report's tables or figures change for the same inputs (2: the paper's numbers,
# 3: the top-up table, 4: hallucinations measured per scenario and kind, the LLM's rate marked as a setting,
# 5: a verdict per claim)
REPORT_FILE = "report.md"
TABLES_FILE = "tables.json"


@dataclasses.dataclass(frozen=True)
class ReportContent:
    """What the report reads from a run's artifacts: the Markdown and ``tables.json`` are both written from it."""

    stages: dict[str, str]  # {stage: artifact id} in run order
    kb: Artifact | None
    hints: Artifact | None  # the run's first gen-hints artifact
    rollout_table: list[dict[str, Any]]
    hint_table: list[dict[str, Any]]
    hints_overall: dict[str, Any]
    evaluated: list[dict[str, Any]]  # Tables 1-3's rows, at main_rate where the profile sweeps
    scm: list[dict[str, Any]]
    swept: list[dict[str, Any]]  # the sweep's rows, each with its rate
    main_rate: float | None  # the sweep's rate of Tables 1-3; None without a sweep
    paper: dict[str, Any]  # the published numbers (paper_results.toml)
    claims: list[dict[str, Any]]
    top_ups: list[dict[str, Any]]
    verdicts: list[dict[str, Any]]


def _markdown(profile: Profile, content: ReportContent, figures: list[tuple[str, str]]) -> str:
    out = [f"# hcrmp-data report: profile `{profile.name}`", ""]
    if profile.pipeline.description:
        out += [profile.pipeline.description, ""]
    out += ["Every number below is read from the artifacts named next to it; `hcrmp-data show ID` prints any of "
            "them, `hcrmp-data verify` rechecks their hashes.", ""]
    out += ["## Artifacts", ""]
    out += md_table(["stage", "artifact"], [(stage, f"`{aid}`") for stage, aid in content.stages.items()])
    out += [""]
    out += verdicts_markdown(content.verdicts)
    if content.evaluated:
        if content.main_rate is not None:
            out += [f"Tables 1-3 below are at the sweep's hallucination rate {content.main_rate:g} (stages ending in "
                    f"`{rate_tag(content.main_rate)}`).", ""]
        out += _paper_markdown(content.paper)
        out += _eval_markdown(content.evaluated, content.scm, profile, content.paper, content.claims)
        if content.top_ups:
            out += top_up_markdown(content.top_ups)
    if content.swept:
        out += sweep_markdown(content.swept)
    if content.kb is not None:
        out += kb_markdown(content.kb)
    if content.rollout_table:
        out += rollouts_markdown(content.rollout_table)
    if content.hints is not None:
        out += hints_markdown(content.hints, content.hint_table, content.hints_overall, profile.report.window_ms)
    if figures:
        out += ["## Figures", ""]
        out += [f"![{caption}]({rel})\n\n*{caption}*\n" for rel, caption in figures]
    out += ["## Not in this report yet", ""]
    if not content.evaluated:
        out += ["- Tables 1-3, learning curves and return distributions: this profile runs no train/eval stages."]
    if "top-up" not in profile.pipeline.stages:
        out += ["- The top-up from training's misses: this profile has no `top-up` stage."]
    if not content.swept:
        out += ["- The hallucination sweep: this profile has no `[sweep]` (see `pipelines/hallucination.toml`)."]
    out += [""]
    return "\n".join(out)


def surrogate_rate(hints: Artifact | None) -> float | None:
    """The hallucination rate the hints artifact's surrogate was set to; None without one (a real LLM)."""
    if hints is None or hints.config.get("backend") != "surrogate":
        return None
    return float(hints.config["surrogate"]["rate"])


def build_report(home: str | Path, profile: Profile, stages: dict[str, str]) -> tuple[Artifact, bool]:
    """Write (or find) the report artifact of a run's stage artifacts (``{stage: id}`` in run order)."""
    from hcrmp_data.export.render import render_episode
    from hcrmp_data.store import ArtifactSpec, Store

    store = Store(home)
    arts = {stage: store.open(aid) for stage, aid in stages.items()}
    kb_art = arts.get("build-kb")
    rollout_arts = [a for s, a in arts.items() if s.startswith("rollout/")]
    hint_arts = [a for s, a in arts.items() if s.startswith("gen-hints")]
    hints_art = hint_arts[0] if hint_arts else None
    checkpoint_stages = [(s, a) for s, a in arts.items() if s.startswith("train/")]
    checkpoint_arts = [a for _, a in checkpoint_stages]
    eval_rate = {name: rate for name, _, rate in profile.eval_stages()}
    rates = profile.sweep.hallucination_rates
    # Tables 1-3 at one rate: the profile's own surrogate rate, or the sweep rate closest to it
    main = min(rates, key=lambda r: abs(r - profile.hints.surrogate.rate)) if rates else None
    eval_arts = [a for s, a in arts.items() if s.startswith("eval/") and eval_rate.get(s) == main]
    sweep_arts = [(eval_rate[s], a) for s, a in arts.items() if s.startswith("eval/") and rates]
    top_up_arts = [(s, a) for s, a in arts.items() if s.startswith("top-up/") and (not rates or s.endswith(
        rate_tag(main)))]
    top_up_bases = {name: stages[variant.stage] for name, _, variant in profile.top_up_stages()
                    if variant.stage in stages}
    top_up_arts = [(s, a) for s, a in top_up_arts if s in top_up_bases]
    paper = load_paper_results()
    config = {"profile": profile.name, "description": profile.pipeline.description,
              "report": dataclasses.asdict(profile.report), "stages": list(stages),
              "paper_results": {"file": PAPER_FILE, "sha256": hashlib.sha256(paper_bytes()).hexdigest()}}
    spec = ArtifactSpec(kind=REPORT_KIND, format_version=FORMAT_VERSION, impl_version=IMPL_VERSION, config=config,
                        inputs=tuple(a.id for a in arts.values()), determinism="platform")

    def fill(writer: Any) -> None:
        rollout_table = rollout_rows(rollout_arts)
        hint_table, overall = hint_rows(rollout_arts, hints_art, profile.report.window_ms) if hints_art else ([], {})
        evaluated = with_paper(eval_rows(eval_arts), paper, reflection_rounds(store, eval_arts))
        claims = claim_rows(paper, evaluated, surrogate_rate(hints_art)) if evaluated else []
        swept = [{**row, "rate": rate} for rate, art in sweep_arts for row in eval_rows([art])]
        judged = sweep_arts if rates else [(None, a) for a in eval_arts]
        runs = collect_runs((rate, art.table("episodes", columns=list(EPISODE_COLUMNS)).to_pylist())
                            for rate, art in judged)
        verdicts = verdict_rows(paper, runs, main) if runs else []
        scm = scm_rows(checkpoint_arts)
        main_evals = {(a.config["scenario"], a.config["density"]): a for a in eval_arts}
        top_ups = top_up_rows(top_up_arts, main_evals, top_up_bases)
        figures: list[tuple[str, str]] = []
        if swept:
            sweep_png(swept, writer.path("figures/hallucination_sweep.png"), profile.report.dpi)
            figures.append(("figures/hallucination_sweep.png", "SR and CR against the surrogate's hallucination "
                            "rate (bootstrap CIs)"))
        if checkpoint_arts:
            curves_png(checkpoint_stages, writer.path("figures/learning_curves.png"), profile.report.dpi)
            figures.append(("figures/learning_curves.png", "learning curves: mean episode return per PPO update "
                            "(from each checkpoint's curve table)"))
        if eval_arts:
            returns_png(eval_arts, writer.path("figures/eval_returns.png"), profile.report.dpi)
            figures.append(("figures/eval_returns.png", "evaluation episode returns by method (Figure 4's "
                            "reward distributions)"))
        for art, row in zip(rollout_arts, rollout_table, strict=True):
            for episode in range(min(profile.report.renders, row["episodes"])):
                rel = f"figures/{row['scenario']}-{row['density']}-ep{episode}.png"
                render_episode(home, art.id, episode, writer.path(rel), hints=hints_art.id if hints_art else None,
                               dpi=profile.report.dpi)
                figures.append((rel, f"{row['scenario']}, {row['density']} density, episode {episode} of "
                                     f"{art.id} (bird's-eye)"))
        if hints_art is not None:
            weights_png(hints_art, writer.path("figures/hint_weights.png"), profile.report.dpi)
            figures.append(("figures/hint_weights.png", f"safety weights of {hints_art.id} by scenario class"))
        content = ReportContent(stages, kb_art, hints_art, rollout_table, hint_table, overall, evaluated, scm, swept,
                                main, paper, claims, top_ups, verdicts)
        writer.write_bytes(REPORT_FILE, _markdown(profile, content, figures).encode("utf-8"))
        tables = {"profile": profile.name, "stages": stages, "rollouts": rollout_table, "hints": hint_table,
                  "hints_overall": overall, "eval": evaluated, "scm": scm, "sweep": swept, "top_up": top_ups,
                  "verdicts": verdicts,
                  "paper": {"title": paper["title"], "source": paper["source"], "file": PAPER_FILE,
                            "sha256": config["paper_results"]["sha256"], "claims": claims}}
        writer.write_json(TABLES_FILE, finite_json(tables))
        writer.set_summary({"profile": profile.name, "stages": len(stages), "figures": len(figures),
                            "methods": sorted({r["method"] for r in evaluated})})

    return store.build(spec, fill)
