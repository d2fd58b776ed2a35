"""The ``hcrmp-data`` command line: a thin layer over the library.

Each area registers its commands from its own module (``cli/sim.py``, ``cli/store.py``, ...);
the ``bench`` group is ``cli/bench.py``'s, and the areas add their benchmarks to it.
Commands parse arguments, call library functions and print; errors raised as ``HcrmpError``
become one line on stderr and exit status 1.
"""

from __future__ import annotations

import sys

import click

from hcrmp_data import __version__
from hcrmp_data.cli import bench as bench_commands
from hcrmp_data.cli import bench_learn as bench_learn_commands
from hcrmp_data.cli import export as export_commands
from hcrmp_data.cli import hints as hints_commands
from hcrmp_data.cli import kb as kb_commands
from hcrmp_data.cli import query as query_commands
from hcrmp_data.cli import repro as repro_commands
from hcrmp_data.cli import rollout as rollout_commands
from hcrmp_data.cli import sim as sim_commands
from hcrmp_data.cli import store as store_commands
from hcrmp_data.cli import train as train_commands
from hcrmp_data.cli._common import Context
from hcrmp_data.errors import HcrmpError
from hcrmp_data.paths import resolve_home


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.option(
    "--home",
    type=click.Path(file_okay=False),
    default=None,
    help="Output root for everything hcrmp-data writes. Default: $HCRMP_HOME, else ./hcrmp-home.",
)
@click.version_option(__version__, prog_name="hcrmp-data")
@click.pass_context
def cli(ctx: click.Context, home: str | None) -> None:
    """Reproduce HCRMP (LLM-hinted multi-critic RL motion planning) offline on SUMO.

    \b
    Start here:
      hcrmp-data drive --policy scripted --scenario all --density all --episodes 5
      hcrmp-data bench env --json
    Every command that reports figures takes --json (one JSON document on stdout).
    """
    ctx.obj = Context(home=resolve_home(home))


for module in (bench_commands, sim_commands, bench_learn_commands, store_commands, kb_commands, rollout_commands,
               hints_commands, query_commands, export_commands, train_commands, repro_commands):
    module.register(cli)


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point: user errors are one line on stderr, never a traceback."""
    try:
        cli.main(args=argv, prog_name="hcrmp-data", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except HcrmpError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        sys.exit(130)
