"""The ``bench`` group: defined once here; each area's CLI module adds its benchmarks to it."""

from __future__ import annotations

import click


@click.group("bench")
def bench_group() -> None:
    """Benchmarks, each against a baseline measured in the same run (learn: beside scripted and trivial policies)."""


def register(group: click.Group) -> None:
    """Add the ``bench`` group to the top-level group."""
    group.add_command(bench_group)
