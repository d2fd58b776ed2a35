"""CLI commands of the export area: ``export-mcap`` (Foxglove logs), ``export-minari`` (offline-RL datasets)
and ``render`` (bird's-eye PNG/GIF)."""

from __future__ import annotations

import click

from hcrmp_data.cli._common import Context, emit_json, json_option


@click.command("export-mcap")
@click.argument("rollout", metavar="ROLLOUT_ID")
@click.option("--episode", "episodes", type=click.IntRange(min=0), multiple=True,
              help="Episode to export (repeatable). Default: every episode, one after the other.")
@click.option("--out", type=click.Path(dir_okay=False), default=None,
              help="Output file. Default: HOME/exports/<rollout id>[-ep<N>...].mcap.")
@click.option("--hints", default=None, metavar="HINTS_ID",
              help="Hints artifact for the /hints topic. Default: the newest one built from this rollout.")
@json_option
@click.pass_obj
def export_mcap_cmd(ctx: Context, rollout: str, episodes: tuple[int, ...], out: str | None, hints: str | None,
                    as_json: bool) -> None:
    """Write episodes of a rollout as MCAP for Foxglove: scene entities, lanes, ego state, hints.

    \b
    Example: hcrmp-data export-mcap rollout-1a2b --episode 0 --episode 3 --out run.mcap
    Open the file in Foxglove; the 3D panel shows /lanes, /ego, /vehicles, /pedestrians, /obstacles
    (frame map, or follow frame ego); Plot /ego/state.speed or /hints.samples[0].weights.safety.
    --json prints {"path", "rollout", "episodes", "messages": {topic: n}, "hints_artifact", "skipped", "bytes"}.
    """
    from hcrmp_data.export.mcap_log import export_mcap

    result = export_mcap(ctx.home, rollout, list(episodes) if episodes else None, out, hints)
    if as_json:
        emit_json(result.to_json())
        return
    total = sum(result.messages.values())
    click.echo(f"wrote {result.path} ({result.bytes} bytes): {len(result.episodes)} episode(s) of {result.rollout}, "
               f"{total} messages on {len(result.messages)} topics")
    for topic, reason in result.skipped.items():
        click.echo(f"skipped {topic}: {reason}")


@click.command("export-minari")
@click.argument("rollout", metavar="ROLLOUT_ID")
@click.option("--out", type=click.Path(file_okay=False), default=None, metavar="DIR",
              help="Minari datasets folder (what MINARI_DATASETS_PATH names); the dataset goes to "
                   "DIR/<dataset id>. Default: HOME/exports/minari.")
@click.option("--dataset-id", default=None, metavar="NAMESPACE/NAME-vN",
              help="Minari dataset id. Default: hcrmp/<scenario>-<density>-v0, e.g. hcrmp/trilemma-medium-v0.")
@click.option("--final-obs", type=click.Choice(["replay", "nan"]), default="replay", show_default=True,
              help="The final observation of each episode, which rollouts do not store: replay the episode "
                   "from its seed and actions (checked step by step against the stored data), or NaN.")
@click.option("--force", is_flag=True, help="Replace a dataset of that id already there, whatever made it.")
@json_option
@click.pass_obj
def export_minari_cmd(ctx: Context, rollout: str, out: str | None, dataset_id: str | None, final_obs: str,
                      force: bool, as_json: bool) -> None:
    """Write every episode of a rollout as a Minari dataset for offline RL (needs the minari extra).

    \b
    Example: hcrmp-data export-minari rollout-1a2b --json
    then:    MINARI_DATASETS_PATH=hcrmp-home/exports/minari \\
             python -c "import minari; print(minari.load_dataset('hcrmp/trilemma-medium-v0'))"
    or:      minari.MinariDataset(PATH) with the PATH this command prints.
    Observations are the env's Box(104) vector, actions Box(2) in [-1, 1]; rewards, terminations,
    truncations and episode seeds are the rollout's; the metadata names the rollout and its content hash.
    An identical export already there is left alone; a different one is refused without --force.
    --json prints {"dataset_id", "path", "episodes", "steps", "rollout", "root", "created"}.
    """
    from hcrmp_data.export.minari_dataset import export_minari

    result = export_minari(ctx.home, rollout, out, dataset_id, force=force, final_obs=final_obs)
    if as_json:
        emit_json(result.to_json())
        return
    verb = "wrote" if result.created else "already there, nothing to do:"
    click.echo(f"{verb} {result.dataset_id} at {result.path}: {result.episodes} episode(s), {result.steps} steps "
               f"of {result.rollout}")
    click.echo(f"load it: MINARI_DATASETS_PATH={result.root} then minari.load_dataset({result.dataset_id!r})")


@click.command("render")
@click.argument("rollout", metavar="ROLLOUT_ID")
@click.option("--episode", type=click.IntRange(min=0), required=True, help="Episode to render.")
@click.option("--out", type=click.Path(dir_okay=False), required=True,
              help="FILE.png (overview, snapshots, speed) or FILE.gif (animation following the ego).")
@click.option("--hints", default=None, metavar="HINTS_ID",
              help="Hints artifact whose scenario classes mark the speed plot. Default: newest built from it.")
@click.option("--dpi", type=click.IntRange(min=30, max=600), default=110, show_default=True, help="Resolution.")
@click.option("--every", type=click.IntRange(min=1), default=5, show_default=True,
              help="GIF only: one frame every N control steps (0.1 s each).")
@json_option
@click.pass_obj
def render_cmd(ctx: Context, rollout: str, episode: int, out: str, hints: str | None, dpi: int, every: int,
               as_json: bool) -> None:
    """Render one episode of a rollout as a bird's-eye PNG (or GIF) for reports.

    \b
    Example: hcrmp-data render rollout-1a2b --episode 0 --out episode0.png
    --json prints {"path", "rollout", "episode", "outcome", "frames", "bytes"}.
    """
    from hcrmp_data.export.render import render_episode

    result = render_episode(ctx.home, rollout, episode, out, hints=hints, dpi=dpi, every=every)
    if as_json:
        emit_json(result.to_json())
    else:
        click.echo(f"wrote {result.path} ({result.bytes} bytes): episode {result.episode} of {result.rollout}, "
                   f"{result.outcome}")


def register(group: click.Group) -> None:
    """Add this area's commands to the top-level group."""
    group.add_command(export_mcap_cmd)
    group.add_command(export_minari_cmd)
    group.add_command(render_cmd)
