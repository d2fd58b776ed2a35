"""``hcrmp-data rollout`` through the real CLI."""

from __future__ import annotations

import json

from click.testing import CliRunner

from hcrmp_data.cli import cli


def test_rollout_json_and_rerun_is_a_noop(tmp_path) -> None:  # noqa: ANN001
    args = ["--home", str(tmp_path), "rollout", "--scenario", "merging", "--density", "low", "--episodes", "1",
            "--seed", "5", "--json"]
    first = CliRunner().invoke(cli, args)
    assert first.exit_code == 0, first.output
    doc = json.loads(first.stdout)
    assert doc["artifact"].startswith("rollout-") and doc["created"] is True
    assert doc["summary"]["episodes"] == 1 and doc["summary"]["distinct_conditions"] > 1
    second = json.loads(CliRunner().invoke(cli, args).stdout)
    assert second["artifact"] == doc["artifact"] and second["created"] is False


def test_print_config_and_bad_policy(tmp_path) -> None:  # noqa: ANN001
    out = CliRunner().invoke(cli, ["--home", str(tmp_path), "rollout", "--print-config"])
    assert out.exit_code == 0 and "hint_period = 10" in out.output
    bad = CliRunner().invoke(cli, ["--home", str(tmp_path), "rollout", "--set", "episdoes=3"])
    assert bad.exit_code != 0 and "episdoes" in str(bad.exception) + bad.output
    import pytest

    from hcrmp_data.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--home", str(tmp_path), "rollout", "--policy", "greedy", "--episodes", "1"])
    assert exc.value.code == 1
