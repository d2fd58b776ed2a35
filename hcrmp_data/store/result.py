"""What every stage's build function returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hcrmp_data.store.artifact import Artifact


@dataclass(frozen=True)
class StageResult:
    """The stage's artifact, whether this call created it (False: it existed, nothing was done), its summary."""

    artifact: Artifact
    created: bool
    summary: dict[str, Any]
