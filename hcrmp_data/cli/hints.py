"""CLI command of the hints area: ``gen-hints``; and ``bench hints`` / ``bench scm``."""

from __future__ import annotations

import click

from hcrmp_data.cli._common import Context, config_options, emit_artifact, emit_json, json_option
from hcrmp_data.cli.bench import bench_group
from hcrmp_data.hints.config import HintsConfig


@click.command("gen-hints")
@click.option("--conditions", "conditions", multiple=True, metavar="ROLLOUT_ID",
              help="Rollout artifact whose conditions to cover (repeatable; several ids after one flag too).")
@click.option("--kb", "kb", default=None, metavar="KB_ID", help="KB index for retrieval. Default: the latest.")
@click.option("--backend", type=click.Choice(["surrogate", "openai"]), default=None,
              help="surrogate (offline, deterministic; default) or openai (any chat-completions server).")
@click.option("--samples", type=click.IntRange(min=1), default=None, help="K responses per condition (default 4).")
@click.option("--temperature", type=click.FloatRange(0.0, 2.0), default=None, help="Sampling temperature (0.7).")
@click.option("--seed", type=int, default=None, help="Run seed of the per-sample seeds (0).")
@click.option("--no-retrieval", "retrieval", flag_value=False, default=None,
              help="Prompts without KB passages, no anchoring (hcrmp-no-csa).")
@click.option("--top-up", "top_up", multiple=True, metavar="MISSES_ID",
              help="Add hints for the conditions a run recorded as misses (a new version); repeat to pool "
                   "several runs' misses.")
@click.option("--hints", "base_hints", default=None, metavar="HINTS_ID",
              help="With --top-up: the hints version to extend. Default: the one the run replayed.")
@click.option("--base-url", default=None, help="openai: server root up to /v1, e.g. http://127.0.0.1:8000/v1.")
@click.option("--model", default=None, help="openai: model name. The key comes from $OPENAI_API_KEY only.")
@click.option("--concurrency", type=click.IntRange(min=1), default=None, help="openai: requests in flight (8).")
@config_options(HintsConfig, section="hints", flags={
    "backend": "backend", "samples": "samples", "temperature": "temperature", "seed": "seed",
    "retrieval": "retrieval", "base_url": "openai.base_url", "model": "openai.model",
    "concurrency": "openai.concurrency"})
@json_option
@click.argument("more_conditions", nargs=-1, metavar="[ROLLOUT_ID]...")
@click.pass_obj
def gen_hints_cmd(ctx: Context, config: HintsConfig, conditions: tuple[str, ...], kb: str | None,
                  top_up: tuple[str, ...], base_hints: str | None, more_conditions: tuple[str, ...],
                  as_json: bool) -> None:
    """Generate K hints per distinct condition of some rollouts and write a hints artifact.

    \b
    Example: hcrmp-data gen-hints --conditions rollout-1a2b rollout-3c4d --kb kb-7a3 --samples 4 --json
    --json prints {"artifact", "path", "created", "summary"}; the summary counts every parse status
    and hallucination kind, and gives latency quantiles and the late share at the 1 s window.
    """
    from tqdm import tqdm

    from hcrmp_data.hints.gen import gen_hints

    with tqdm(desc="gen-hints", unit="hint", disable=None, leave=False) as bar:
        result = gen_hints(ctx.home, config, conditions=(*conditions, *more_conditions), kb=kb, top_up=top_up or None,
                           base_hints=base_hints, progress=bar.update)
    emit_artifact(result.artifact, result.created, as_json, summary=result.summary)


@click.command("scm")
@click.option("--queries", type=click.IntRange(min=100), default=2000, show_default=True,
              help="Fallback searches timed per bank size.")
@click.option("--seed", type=int, default=0, show_default=True)
@json_option
def bench_scm_cmd(queries: int, seed: int, as_json: bool) -> None:
    """SCM fallback search p50/p99 at 10k and 100k bank entries, next to brute-force numpy.

    \b
    --json prints exactly {"10000": {"p50_us", "p99_us", "bruteforce_p99_us"}, "100000": {...}}.
    One thread; random distinct conditions of the grid; the text output adds recall vs brute force.
    """
    from hcrmp_data.hints.bench import bench_scm

    result = bench_scm(queries=queries, seed=seed)
    if as_json:
        emit_json({size: {k: r[k] for k in ("p50_us", "p99_us", "bruteforce_p99_us")} for size, r in result.items()})
        return
    click.echo("| entries | p50 us | p99 us | CPU p50 us | CPU p99 us | brute-force p50 us | brute-force p99 us "
               "| brute-force CPU p99 us | recall@1 | build s |")
    click.echo("|---|---|---|---|---|---|---|---|---|---|")
    for size, r in result.items():
        click.echo(f"| {size} | {r['p50_us']} | {r['p99_us']} | {r['cpu_p50_us']} | {r['cpu_p99_us']} "
                   f"| {r['bruteforce_p50_us']} | {r['bruteforce_p99_us']} | {r['bruteforce_cpu_p99_us']} "
                   f"| {r['recall']:.3f} | {r['build_s']} |")


@click.command("hints")
@click.option("--conditions", type=click.IntRange(min=10), default=1000, show_default=True,
              help="Random grid conditions (x 4 samples) for the surrogate.")
@click.option("--requests", "requests_", type=click.IntRange(min=20), default=400, show_default=True,
              help="openai-backend requests against the local server.")
@click.option("--delay-ms", type=click.FloatRange(min=0), default=20.0, show_default=True,
              help="Model time the local server waits per request.")
@json_option
def bench_hints_cmd(conditions: int, requests_: int, delay_ms: float, as_json: bool) -> None:
    """Surrogate hints/s, and openai-backend requests/s at concurrency 8 vs 1 on a local server.

    --json prints {"surrogate": {"hints", "backend_hints_per_s", "pipeline_hints_per_s"},
    "openai": {"server_delay_ms", "requests", "requests_per_s_c8", "requests_per_s_c1", "speedup"}}.
    """
    from hcrmp_data.hints.bench import bench_hints

    result = bench_hints(conditions=conditions, openai_requests=requests_, delay_ms=delay_ms)
    if as_json:
        emit_json(result)
        return
    s, o = result["surrogate"], result["openai"]
    click.echo(f"surrogate: {s['backend_hints_per_s']:.0f} hints/s (backend), {s['pipeline_hints_per_s']:.0f} "
               f"hints/s (parse + anchor + encode), {s['hints']} hints")
    click.echo(f"openai (local server, {o['server_delay_ms']} ms/request): {o['requests_per_s_c8']:.1f} req/s at "
               f"concurrency 8, {o['requests_per_s_c1']:.1f} at 1 ({o['speedup']}x)")


def register(group: click.Group) -> None:
    """Add ``gen-hints`` to the top-level group, and ``bench hints`` / ``bench scm`` to the ``bench`` group."""
    group.add_command(gen_hints_cmd)
    bench_group.add_command(bench_hints_cmd)
    bench_group.add_command(bench_scm_cmd)

