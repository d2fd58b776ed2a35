"""The drive and bench commands through the real CLI."""

from __future__ import annotations

import json

from click.testing import CliRunner

from hcrmp_data.cli import cli


def test_drive_json_rows(tmp_path) -> None:  # noqa: ANN001
    result = CliRunner().invoke(cli, ["--home", str(tmp_path), "drive", "--scenario", "overtaking", "--density",
                                      "low", "--episodes", "2", "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    assert len(rows) == 1
    assert set(rows[0]) == {"scenario", "density", "episodes", "SR", "CR", "AS", "TD", "TS", "SV", "AV"}
    assert rows[0]["SR"] + rows[0]["CR"] <= 100.0 and rows[0]["episodes"] == 2
    assert list((tmp_path / "logs").glob("sumo-*.log"))  # SUMO's messages went under --home


def test_scripted_driver_solves_overtaking_at_low_density(tmp_path) -> None:  # noqa: ANN001
    result = CliRunner().invoke(cli, ["--home", str(tmp_path), "drive", "--scenario", "overtaking", "--density",
                                      "low", "--episodes", "10", "--json"])
    assert json.loads(result.stdout)[0]["SR"] >= 60.0  # solvable: the seeded 10 episodes give 80%


def test_unknown_scenario_is_one_line_error(tmp_path) -> None:  # noqa: ANN001
    result = CliRunner().invoke(cli, ["--home", str(tmp_path), "drive", "--scenario", "roundabout"])
    assert result.exit_code != 0 and "roundabout" in result.output


def test_bench_env_json_shape(tmp_path) -> None:  # noqa: ANN001
    from hcrmp_data.sim.bench import bench_env

    out = bench_env(density="low", episodes=1, log_dir=tmp_path, scenarios=("merging",), rounds=1)
    row = out["scenarios"]["merging"]
    assert set(row) >= {"env_steps_per_s", "raw_steps_per_s", "ratio", "vehicles"}
    assert row["env_steps_per_s"] > 0 and row["raw_steps_per_s"] > 0
    assert out["kernels"] == "c"  # the C kernels are built here (tests/sim/test_native_kernels.py)
