"""CLI command of the pipelines area: ``repro --profile NAME``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from hcrmp_data.cli._common import Context, dumps_toml, emit_json, json_option


class _Display:
    """One line per stage on stderr, and a progress bar for stages with items (rollout episodes, train steps)."""

    def __init__(self) -> None:
        self._bar: Any = None

    def start(self, index: int, total: int, stage: str, items: int | None) -> Callable[[int], None] | None:
        click.echo(f"[{index}/{total}] {stage} ...", err=True)
        if items is None:
            return None
        from tqdm import tqdm

        unit = "step" if stage.startswith("train/") else "ep"
        self._bar = tqdm(total=items, desc=f"  {stage}", unit=unit, disable=None, leave=False)
        return self._bar.update

    def done(self, run: Any) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        state = "built" if run.created else "exists, skipped"
        click.echo(f"      {run.stage}: {state} {run.artifact.id} ({run.seconds:.1f} s)", err=True)


@click.command("repro")
@click.option("--profile", "profile_name", required=True, metavar="NAME|FILE",
              help="A profile of pipelines/ (micro, smoke, ...) or a profile TOML file.")
@click.option("--print-config", is_flag=True, help="Print the resolved profile and exit.")
@click.option("--shard", "shard_text", default=None, metavar="I/N",
              help="Run part I of N (by training cell; no report): merge the N homes with `hcrmp-data merge`, "
                   "then a plain run writes the report.")
@click.option("--engine", type=click.Choice(["local", "ray"]), default="local", show_default=True,
              help="Where train/eval tasks run: this machine, or Ray tasks (the ray extra). Same artifacts.")
@click.option("--jobs", type=click.IntRange(min=1), default=1, show_default=True,
              help="local: train/eval tasks at once (each spawns its own env workers).")
@click.option("--ray-address", default=None, metavar="ADDR",
              help="ray: a running cluster (e.g. auto or ray://head:10001); default: start a local Ray instance.")
@json_option
@click.pass_obj
def repro_cmd(ctx: Context, profile_name: str, print_config: bool, shard_text: str | None, engine: str, jobs: int,
              ray_address: str | None, as_json: bool) -> None:
    """Run a pipeline profile stage by stage and write its report.

    \b
    Stages: build-kb -> rollout -> gen-hints -> train -> top-up -> eval -> report.
    Example: hcrmp-data repro --profile smoke
    Scale out: hcrmp-data repro --profile paper --shard 2/4   (on each of 4 machines), or --engine ray.
    Finished stages are skipped on a rerun (their artifacts exist); a killed run resumes.
    --json prints {"artifact", "path", "report", "artifacts": {stage: id}} (artifact: the report's id;
    with --shard, the last stage's and report null).
    """
    from hcrmp_data.pipelines.config import load_profile, profile_dict
    from hcrmp_data.pipelines.engines import EngineOptions
    from hcrmp_data.pipelines.runner import Shard, run_profile

    shard = Shard.parse(shard_text) if shard_text else None
    options = EngineOptions(engine, jobs, ray_address)
    profile, path = load_profile(profile_name)
    if print_config:
        if as_json:
            emit_json(profile_dict(profile))
        else:
            click.echo(dumps_toml(profile_dict(profile)), nl=False)
        return
    part = f", shard {shard.index}/{shard.count}" if shard else ""
    click.echo(f"repro: profile {profile.name} ({path}){part} into {ctx.home}", err=True)
    result = run_profile(ctx.home, profile, progress=_Display(), engine=options.make(), shard=shard)
    doc = result.to_json()
    if as_json:
        emit_json(doc)
    else:
        click.echo(f"report {doc['artifact']}: {doc['report']}" if doc["report"] else
                   f"shard done: {len(result.runs)} stages; merge the shards' homes (hcrmp-data merge) and run "
                   "without --shard for the report")


def register(group: click.Group) -> None:
    """Add this area's commands to the top-level group."""
    group.add_command(repro_cmd)
