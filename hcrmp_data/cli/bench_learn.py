"""CLI command ``bench learn``: learning curves and evaluation SR beside scripted and trivial policies."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from hcrmp_data.cli._common import Context, emit_json, json_option
from hcrmp_data.cli.bench import bench_group


class _Bars:
    """One tqdm bar per phase on stderr (inputs, train + eval, references); notes print above it."""

    def __init__(self) -> None:
        self._bar: Any = None

    def phase(self, name: str, total: int, unit: str) -> None:
        from tqdm import tqdm

        self.close()
        self._bar = tqdm(total=total, desc=name, unit=unit, disable=None, leave=False, file=sys.stderr,
                         unit_scale=unit == "step")

    def advance(self, n: int) -> None:
        if self._bar is not None:
            self._bar.update(n)

    def note(self, text: str) -> None:
        from tqdm import tqdm

        tqdm.write(text, file=sys.stderr)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


@click.command("learn")
@click.option("--methods", "methods", multiple=True, default=("ppo,hcrmp",), show_default=True, metavar="M[,M...]",
              help="Learned methods, comma-separated or repeated (train --method names).")
@click.option("--cells", "cells", multiple=True, default=("all",), show_default=True, metavar="S/D[,S/D...]",
              help="SCENARIO/DENSITY cells, comma-separated or repeated; all = the 12 cells of 4 scenarios x "
                   "low/medium/high; a part may be all, e.g. trilemma/all.")
@click.option("--steps", type=click.IntRange(min=1), default=150_000, show_default=True,
              help="Env steps per training run (rounded up to whole PPO rollouts).")
@click.option("--seeds", "seeds", multiple=True, default=("0",), show_default=True, metavar="K[,K...]",
              help="Training seeds, e.g. --seeds 0,1,2.")
@click.option("--episodes", type=click.IntRange(min=1), default=50, show_default=True,
              help="Paired evaluation episodes per checkpoint and per reference policy (same plans for all).")
@click.option("--jobs", type=click.IntRange(min=1), default=2, show_default=True,
              help="Independent (method, cell, seed) trainings and cell evaluations at once; each training "
                   "spawns its own env workers (ppo.n_envs). Also the reference policies' worker count.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Folder for learn.json, learn.md, learn.png (replaced each run). Default: HOME/bench/learn.")
@click.option("--kb-embedder", type=click.Choice(["minilm", "hash"]), default="minilm", show_default=True,
              help="The KB's embedder for the hints (minilm as the profiles; hash is fast, for tests).")
@click.option("--rollout-episodes", type=click.IntRange(min=1), default=10, show_default=True,
              help="Scripted rollout episodes per cell: the conditions the surrogate hints answer.")
@click.option("--hint-samples", type=click.IntRange(min=1), default=4, show_default=True,
              help="Surrogate hint samples per condition.")
@click.option("--hint-rounds", type=click.IntRange(min=1), default=1, show_default=True,
              help="Training rounds of a hint method (hcrmp): each round trains from scratch on the last "
                   "round's hints topped up with that round's training misses; the last is evaluated.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override the shared train config, e.g. --set ppo.n_envs=2 --set scm.preseed=false "
                   "(repeatable; method, scenario, density, steps and seed are set per run).")
@click.option("--fail-on-floors", is_flag=True, help="Exit with status 1 when a floor fails (after writing).")
@json_option
@click.pass_obj
def bench_learn_cmd(ctx: Context, methods: tuple[str, ...], cells: tuple[str, ...], steps: int,
                    seeds: tuple[str, ...], episodes: int, jobs: int, out_dir: str | None, kb_embedder: str,
                    rollout_episodes: int, hint_samples: int, hint_rounds: int, overrides: tuple[str, ...],
                    fail_on_floors: bool, as_json: bool) -> None:
    """Train methods per cell and seed, evaluate them beside scripted, zero and brake policies.

    \b
    Rows per cell: each learned method (its checkpoints' evaluation, SR and CR in % of episodes),
    then scripted (IDM + lane changes), zero (action [0, 0]: reset speed, straight wheel) and brake
    (action [-1, 0]: stop and stand), all on the same evaluation plans. Floors: ppo SR >= 60 on
    overtaking/low and merging/low; every learned SR >= max(zero, brake) + 20; hcrmp CR < 50 on trilemma.
    Trainings, rollouts, hints and evaluations are store artifacts under --home: a rerun finds them.
    Example: hcrmp-data bench learn --cells overtaking/low,merging/low --steps 150000 --seeds 0,1,2
    --json prints {"rows", "floors", "wall_s", "config", "inputs", "home", "files"}.
    """
    from hcrmp_data.rl import bench
    from hcrmp_data.rl.bench_report import markdown, write_outputs

    config = bench.LearnBenchConfig(
        methods=bench.parse_names(methods, "--methods"), cells=bench.parse_cells(cells), steps=steps,
        seeds=bench.parse_seeds(seeds), episodes=episodes, jobs=jobs, train=bench.train_base(overrides),
        kb_embedder=kb_embedder, rollout_episodes=rollout_episodes, hint_samples=hint_samples,
        hint_rounds=hint_rounds)
    bench.check_ppo(config)  # a bad --set ppo.KEY fails here, before anything is built
    out = Path(out_dir) if out_dir else ctx.home.joinpath(*bench.BENCH_DIR)
    click.echo(f"bench learn: {len(config.methods)} methods x {len(config.cells)} cells x {len(config.seeds)} seeds "
               f"into {ctx.home}", err=True)
    bars = _Bars()
    try:
        result = bench.run_learn_bench(ctx.home, config, progress=bars)
    finally:
        bars.close()
    files = write_outputs(out, result.document, result.curves)
    doc = result.document
    if as_json:
        emit_json(doc)
    else:
        click.echo(markdown(doc), nl=False)
        click.echo(f"wrote {', '.join(files.values())}")
    failed = [f for f in doc["floors"] if not f["pass"]]
    if fail_on_floors and failed:
        from hcrmp_data.errors import HcrmpError

        first = failed[0]
        raise HcrmpError(f"bench learn: {len(failed)} of {len(doc['floors'])} floors failed, first: {first['rule']} "
                         f"({first['method']} {first['scenario']}/{first['density']}: {first['metric']} "
                         f"{first['value']:.1f})")


def register(group: click.Group) -> None:
    """Add ``bench learn`` to the ``bench`` group (``cli/bench.py`` adds that group to ``group``)."""
    bench_group.add_command(bench_learn_cmd)
