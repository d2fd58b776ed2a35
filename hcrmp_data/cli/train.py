"""CLI commands of the rl area: ``train`` and ``eval``."""

from __future__ import annotations

import sys
from typing import Any

import click

from hcrmp_data.cli._common import Context, config_options, emit_json, json_option
from hcrmp_data.names import DENSITY_CHOICES, SCENARIOS
from hcrmp_data.rl.config import EvalConfig, TrainConfig

METHOD_NAMES = ("ppo", "mc-ppo", "hcrmp", "hcrmp-no-asr", "hcrmp-no-csa", "hcrmp-no-scm", "llm-reward", "vlm-reward",
                "curriculum-ppo")


def _artifact_document(result: Any, **extra: Any) -> dict[str, Any]:
    artifact = result.artifact
    return {"artifact": artifact.id, "path": str(artifact.path), "sha256": artifact.manifest.get("content_hash"),
            "created": result.created, **extra}


@click.command("train")
@click.option("--method", default=None, metavar="METHOD",
              help=f"One of: {', '.join(METHOD_NAMES)} (docs/rl.md maps them to the paper's rows).")
@click.option("--scenario", type=click.Choice(SCENARIOS), default=None, help="Driving condition.")
@click.option("--density", type=click.Choice(DENSITY_CHOICES), default=None,
              help="Traffic density; mixed draws one per episode (curriculum-ppo follows its schedule).")
@click.option("--hints", default=None, metavar="HINTS_ID", help="Hints artifact replayed by the Semantic Cache.")
@click.option("--steps", type=click.IntRange(min=1), default=None, help="Env steps over all envs.")
@click.option("--seed", type=int, default=None, help="Run seed.")
@click.option("--envs", type=click.IntRange(min=1), default=None, help="Parallel envs (ppo.n_envs, 4).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Env processes simulating at once (default: all envs); the result never depends on it.")
@click.option("--iterations", type=click.IntRange(min=0), default=None,
              help="llm-reward reflection rounds: outcomes fed back into revised hints versions (0).")
@config_options(TrainConfig, section="train", flags={
    "method": "method", "scenario": "scenario", "density": "density", "steps": "steps", "seed": "seed",
    "iterations": "iterations", "envs": "ppo.n_envs"})
@json_option
@click.pass_obj
def train_cmd(ctx: Context, config: TrainConfig, hints: str | None, workers: int | None, as_json: bool) -> None:
    """Train one method and write a checkpoint artifact (weights, curves, SCM lookups and misses).

    \b
    Example: hcrmp-data train --method hcrmp --scenario overtaking --density medium --hints hints-1a2b \\
             --steps 100000 --seed 0 --json
    --json prints {"artifact", "path", "sha256", "created", "summary"}; sha256 is the content hash.
    """
    from tqdm import tqdm

    from hcrmp_data.rl.methods import get_method
    from hcrmp_data.rl.train_stage import train_checkpoint, train_spec

    if hints is not None and not get_method(config.method).needs_hints:
        click.echo(f"note: --method {config.method} reads no hints; --hints {hints} is not used", err=True)
        hints = None
    _, _, ppo, _ = train_spec(ctx.home, config, hints)
    recent: list[float] = []
    rounds = config.iterations + 1
    base = [0]  # env steps of finished reflection rounds
    with tqdm(total=rounds * ppo.n_updates * ppo.batch_size, desc=f"train {config.method}", unit="step",
              disable=None, leave=False, file=sys.stderr) as bar:

        def progress(row: Any, shares: dict[str, float]) -> None:
            if row.update == 1 and bar.n > base[0]:
                base[0] = bar.n
            if row.mean_return == row.mean_return:
                recent.append(row.mean_return)
            post = {"steps/s": f"{row.steps_per_s:.0f}",
                    "return": f"{sum(recent[-5:]) / len(recent[-5:]):.2f}" if recent else "-"}
            if shares:
                post["delivered"] = f"{shares.get('hint_delivered', 0.0):.2f}"
            bar.set_postfix(post)
            bar.update(base[0] + row.env_steps - bar.n)

        result = train_checkpoint(ctx.home, config, hints, workers=workers, progress=progress)
    if as_json:
        emit_json(_artifact_document(result, summary=result.summary))
    elif result.created:
        click.echo(f"built {result.artifact.id} at {result.artifact.path} ({result.artifact.manifest['content_hash']})")
    else:
        click.echo(f"{result.artifact.id} already exists at {result.artifact.path}: nothing to do "
                   "(same inputs, same id)")


@click.command("eval")
@click.option("--checkpoint", "checkpoints", multiple=True, required=True, metavar="ID",
              help="Checkpoint artifact (repeat: one per training seed, for the seed-level bootstrap).")
@click.option("--episodes", type=click.IntRange(min=1), default=None, help="Episodes per checkpoint (20).")
@click.option("--scenario", type=click.Choice(SCENARIOS), default=None, help="Default: the training scenario.")
@click.option("--density", type=click.Choice(DENSITY_CHOICES), default=None, help="Default: the training density.")
@click.option("--workers", type=click.IntRange(min=1), default=1, help="Worker processes (one SUMO each).")
@click.option("--replay-hints", "replay_hints", multiple=True, metavar="TOPPED_UP_ID",
              help="A top-up (gen-hints --top-up) of a checkpoint's training hints: those checkpoints replay it "
                   "instead (repeatable: one per hints version).")
@config_options(EvalConfig, section="eval", flags={"episodes": "episodes", "scenario": "scenario",
                                                  "density": "density"})
@json_option
@click.pass_obj
def eval_cmd(ctx: Context, config: EvalConfig, checkpoints: tuple[str, ...], workers: int,
             replay_hints: tuple[str, ...], as_json: bool) -> None:
    """Evaluate checkpoints on fixed seeds (disjoint from training, the same for every method).

    \b
    Example: hcrmp-data eval --checkpoint checkpoint-1a2b --checkpoint checkpoint-3c4d --episodes 50 --json
    Writes an eval artifact (episodes, steps, lookups, misses, metrics + metrics.md/.csv/.json);
    --json prints {"artifact", "path", "sha256", "created", "metrics": [rows]}; text prints the table.
    """
    from hcrmp_data.rl.eval_stage import evaluate_checkpoints
    from hcrmp_data.rl.outputs import metrics_markdown

    result = evaluate_checkpoints(ctx.home, list(checkpoints), config, workers=workers, replay_hints=replay_hints)
    rows = result.summary.get("metrics", [])
    if as_json:
        emit_json(_artifact_document(result, metrics=rows))
    else:
        click.echo(metrics_markdown(rows, config.confidence), nl=False)
        click.echo(f"{'built' if result.created else 'found'} {result.artifact.id} at {result.artifact.path}")


def register(group: click.Group) -> None:
    """Add ``train`` and ``eval`` to the top-level group."""
    group.add_command(train_cmd)
    group.add_command(eval_cmd)
