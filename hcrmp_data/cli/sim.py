"""CLI commands of the simulation area: ``drive`` and ``bench env``."""

from __future__ import annotations

import click

from hcrmp_data.cli._common import Context, emit_json, json_option
from hcrmp_data.cli.bench import bench_group
from hcrmp_data.names import DENSITIES, SCENARIOS
from hcrmp_data.paths import logs_dir


@click.command("drive")
@click.option("--policy", type=click.Choice(["scripted", "random"]), default="scripted", show_default=True,
              help="scripted: IDM + MOBIL-like lane changes; random: uniform actions.")
@click.option("--scenario", "scenarios", multiple=True, default=("all",), show_default=True,
              type=click.Choice(("all", *SCENARIOS)), help="Driving condition (repeatable).")
@click.option("--density", "densities", multiple=True, default=("all",), show_default=True,
              type=click.Choice(("all", *DENSITIES)), help="Traffic density (repeatable).")
@click.option("--episodes", default=10, show_default=True, type=click.IntRange(min=1), help="Episodes per cell.")
@click.option("--seed", default=0, show_default=True, type=int, help="Run seed; episode seeds derive from it.")
@click.option("--workers", default=2, show_default=True, type=click.IntRange(min=1),
              help="Worker processes (one SUMO simulation each).")
@json_option
@click.pass_obj
def drive_cmd(ctx: Context, policy: str, scenarios: tuple[str, ...], densities: tuple[str, ...], episodes: int,
              seed: int, workers: int, as_json: bool) -> None:
    """Drive a policy through the scenarios and print the SR/CR/AS/TD/TS/SV/AV table.

    \b
    SR, CR: % of episodes that succeeded / collided; AS: mean speed (m/s); TD: distance (m);
    TS: duration (s); SV: std of speed (m/s); AV: std of longitudinal acceleration (m/s^2).
    Example: hcrmp-data drive --scenario merging --density high --episodes 20 --json
    """
    from tqdm import tqdm

    from hcrmp_data.sim.drive import drive, expand, format_table

    scen = expand(scenarios, SCENARIOS, "scenario")
    dens = expand(densities, DENSITIES, "density")
    with tqdm(total=len(scen) * len(dens), desc="drive", unit="cell", disable=None, leave=False) as bar:
        rows = drive(scen, dens, episodes, seed, policy, logs_dir(ctx.home), workers,
                     progress=lambda row: bar.update(1))
    if as_json:
        emit_json(rows)
    else:
        click.echo(format_table(rows))


@click.command("env")
@click.option("--density", default="medium", show_default=True, type=click.Choice(DENSITIES))
@click.option("--episodes", default=3, show_default=True, type=click.IntRange(min=1),
              help="Episodes per scenario (resets are included in the timing).")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--rounds", default=3, show_default=True, type=click.IntRange(min=1),
              help="Rounds, each a fresh process pairing every env episode with its raw twin; medians "
                   "are reported.")
@json_option
@click.pass_obj
def bench_env_cmd(ctx: Context, density: str, episodes: int, seed: int, rounds: int, as_json: bool) -> None:
    """Env steps/s per scenario next to raw libsumo on the same network and traffic.

    Each round runs alone in a fresh process on one core, the env episode and its raw twin back to
    back. Raw libsumo uses the same SUMO options and traffic plan and moves the ego by the same calls,
    with no observation or reward work. HCRMP_KERNELS=python times the plain-Python kernels instead of
    the C ones.
    """
    from hcrmp_data.sim.bench import bench_env

    result = bench_env(density=density, episodes=episodes, seed=seed, log_dir=logs_dir(ctx.home), rounds=rounds)
    if as_json:
        emit_json(result)
        return
    click.echo(f"density {density}, {episodes} episodes, medians of {rounds} rounds, {result['kernels']} kernels")
    click.echo("| scenario | env steps/s | raw libsumo steps/s | ratio (min) | vehicles |")
    click.echo("|---|---|---|---|---|")
    for name, r in result["scenarios"].items():
        click.echo(f"| {name} | {r['env_steps_per_s']:.0f} | {r['raw_steps_per_s']:.0f} | {r['ratio']:.2f} "
                   f"({r['ratio_min']:.2f}) | {r['vehicles']:.0f} |")


def register(group: click.Group) -> None:
    """Add ``drive`` to the top-level group, and ``bench env`` to the ``bench`` group."""
    group.add_command(drive_cmd)
    bench_group.add_command(bench_env_cmd)
