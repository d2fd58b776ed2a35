"""SUMO test fixtures: libsumo holds one simulation per process, so every env is closed after use."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

import hcrmp_data.sim  # noqa: F401  registers the env ids


@pytest.fixture
def make(tmp_path) -> Iterator:  # noqa: ANN001
    """Build envs whose SUMO logs go to tmp_path; all are closed at teardown."""
    from hcrmp_data.sim.env import HcrmpDrivingEnv

    envs = []

    def factory(scenario: str = "overtaking", density: str = "medium", **kwargs) -> HcrmpDrivingEnv:  # noqa: ANN003
        env = HcrmpDrivingEnv(scenario, density, log_dir=tmp_path, **kwargs)
        envs.append(env)
        return env

    yield factory
    for env in envs:
        env.close()
