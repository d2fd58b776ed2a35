"""Shared CLI plumbing: the context object and the one ``--json`` convention."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click


@dataclass
class Context:
    """What every command gets from the group: the resolved output root."""

    home: Path


def emit_json(document: Any) -> None:
    """Print one JSON document on stdout (NaN/inf become null so the output stays valid JSON)."""
    click.echo(json.dumps(_finite(document), indent=2, sort_keys=False))


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


json_option = click.option("--json", "as_json", is_flag=True, help="Print one JSON document on stdout.")
