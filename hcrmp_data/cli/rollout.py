"""CLI command of the rollout area: ``rollout``."""

from __future__ import annotations

import click

from hcrmp_data.cli._common import Context, config_options, emit_artifact, json_option
from hcrmp_data.names import DENSITIES, SCENARIOS
from hcrmp_data.rollout.config import RolloutConfig


@click.command("rollout")
@click.option("--scenario", type=click.Choice(SCENARIOS), default=None, help="Driving condition.")
@click.option("--density", type=click.Choice(DENSITIES), default=None, help="Traffic density.")
@click.option("--episodes", type=click.IntRange(min=1), default=None, help="Number of episodes.")
@click.option("--seed", type=int, default=None, help="Run seed; episode seeds derive from it.")
@click.option("--policy", default=None, metavar="scripted|random|CHECKPOINT",
              help="scripted (IDM + lane changes), random, or a checkpoint directory / artifact id.")
@click.option("--workers", type=click.IntRange(min=1), default=None, help="Worker processes (one SUMO each).")
@config_options(RolloutConfig, section="rollout", flags={name: name for name in (
    "scenario", "density", "episodes", "seed", "policy", "workers")})
@json_option
@click.pass_obj
def rollout_cmd(ctx: Context, config: RolloutConfig, as_json: bool) -> None:
    """Roll a policy out and write a rollout artifact (episodes, steps, agents, conditions).

    \b
    Example: hcrmp-data rollout --scenario merging --density high --episodes 20 --seed 1 --json
    --json prints {"artifact", "path", "created", "summary"}.
    """
    from hcrmp_data.rollout.build import build_rollout

    result = build_rollout(ctx.home, config)
    emit_artifact(result.artifact, result.created, as_json, summary=result.summary)


def register(group: click.Group) -> None:
    """Add this area's commands to the top-level group."""
    group.add_command(rollout_cmd)
