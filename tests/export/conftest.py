"""A small real rollout (SUMO in a spawned worker), a hash-embedder KB and surrogate hints built from it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class ExportHome:
    home: Path
    rollout: str  # trilemma, 2 episodes, with a hints artifact built from it
    bare_rollout: str  # occluded pedestrian, 1 episode, no hints
    hints: str


@pytest.fixture(scope="session")
def export_home(tmp_path_factory: pytest.TempPathFactory) -> ExportHome:
    from hcrmp_data.hints.config import HintsConfig
    from hcrmp_data.hints.gen import gen_hints
    from hcrmp_data.kb.build import build_kb
    from hcrmp_data.rollout import RolloutConfig, build_rollout

    home = tmp_path_factory.mktemp("export-home")
    rollout = build_rollout(home, RolloutConfig(scenario="trilemma", density="medium", episodes=2, workers=1,
                                                seed=3)).artifact.id
    bare = build_rollout(home, RolloutConfig(scenario="occluded_pedestrian", density="high", episodes=1,
                                             workers=1)).artifact.id
    kb = build_kb(home, embedder="hash", corpus=str(ROOT / "kb")).artifact.id
    hints = gen_hints(home, HintsConfig(samples=2), conditions=[rollout], kb=kb).artifact.id
    return ExportHome(home, rollout, bare, hints)
