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


@pytest.fixture(params=["c", "python"])
def kernels(request, monkeypatch) -> str:  # noqa: ANN001
    """Run a test with the C kernels (``_native.c``) and again with the plain-Python ones."""
    from hcrmp_data.sim import native

    if request.param == "python":
        monkeypatch.setattr(native, "c", None)
    elif native.c is None:
        pytest.fail("the C kernels are not built: reinstall the package with a C compiler (make test does)")
    return request.param
