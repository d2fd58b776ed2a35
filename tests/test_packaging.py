"""A built wheel carries every data file the package reads, and a SUMO episode starts from it.

`make` installs the package editable, which reads data files from the checkout and so hides a
package-data glob that misses one. These tests build the wheel the way `pip install .` and the
Docker image do, and look inside it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "hcrmp_data"
NOT_DATA = {".py", ".c", ".so", ".pyc", ".pyd"}  # sources compiled or imported, and build outputs


def package_data_files() -> list[str]:
    """Every non-Python file under the package in the checkout, as a wheel path (hcrmp_data/...)."""
    out = []
    for path in PACKAGE.rglob("*"):
        if path.is_file() and path.suffix not in NOT_DATA and "__pycache__" not in path.parts:
            out.append(path.relative_to(ROOT).as_posix())
    return sorted(out)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    build = tmp_path_factory.mktemp("build")
    env = {**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"}
    # a copy of the working tree's sources: the build must not leave build/ or *.egg-info in the checkout
    src = build / "src"
    for path in [ROOT / "pyproject.toml", ROOT / "README.md", *PACKAGE.rglob("*")]:
        if path.is_file() and "__pycache__" not in path.parts and path.suffix not in {".so", ".pyc"}:
            target = src / path.relative_to(ROOT)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(path.read_bytes())
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(src)],
        capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    (found,) = out.glob("hcrmp_data-*.whl")
    return found


def test_the_wheel_holds_every_data_file_of_the_package(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = package_data_files()
    assert "hcrmp_data/sim/networks/vtypes.add.xml" in expected  # the file an earlier glob left out
    missing = [name for name in expected if name not in names]
    assert not missing, f"package-data in pyproject.toml leaves out: {missing}"


def test_a_sumo_episode_starts_from_the_installed_wheel(wheel: Path, tmp_path: Path) -> None:
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
                   check=True, capture_output=True, timeout=300)
    script = (
        "import sys; sys.path.insert(0, sys.argv[1])\n"
        "import hcrmp_data\n"
        "assert hcrmp_data.__file__.startswith(sys.argv[1]), hcrmp_data.__file__\n"
        "from hcrmp_data.sim.env import HcrmpDrivingEnv\n"
        "env = HcrmpDrivingEnv(scenario='merging', density='low')\n"
        "env.reset(seed=0)\n"
        "env.step(env.action_space.sample() * 0)\n"
        "env.close()\n"
        "print('ok')\n"
    )
    # run outside the checkout, so that nothing is read from it
    result = subprocess.run([sys.executable, "-c", script, str(target)], cwd=tmp_path, capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr[-2000:]
