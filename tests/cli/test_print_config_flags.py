"""``--print-config`` prints the config a command would run, its own flags included."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli

CASES = [
    (["train", "--method", "hcrmp", "--scenario", "merging", "--density", "high", "--steps", "5", "--seed", "3",
      "--envs", "2", "--iterations", "1"],
     {"method": "hcrmp", "scenario": "merging", "density": "high", "steps": 5, "seed": 3, "iterations": 1,
      "ppo": {"n_envs": 2}}),
    (["eval", "--checkpoint", "checkpoint-x", "--episodes", "7", "--scenario", "trilemma", "--density", "low"],
     {"episodes": 7, "scenario": "trilemma", "density": "low"}),
    (["rollout", "--scenario", "merging", "--density", "low", "--episodes", "2", "--seed", "9", "--policy", "random",
      "--workers", "1"],
     {"scenario": "merging", "density": "low", "episodes": 2, "seed": 9, "policy": "random", "workers": 1}),
    (["gen-hints", "--backend", "openai", "--samples", "2", "--temperature", "0.1", "--seed", "4", "--no-retrieval",
      "--base-url", "http://127.0.0.1:9/v1", "--model", "m", "--concurrency", "3"],
     {"backend": "openai", "samples": 2, "temperature": 0.1, "seed": 4, "retrieval": False,
      "openai": {"base_url": "http://127.0.0.1:9/v1", "model": "m", "concurrency": 3}}),
    (["build-kb", "--corpus", "elsewhere", "--embedder", "hash", "--hash-dim", "64"],
     {"corpus": "elsewhere", "embedder": "hash", "hash_dim": 64}),
]


def _subset(printed: dict, expected: dict) -> dict:
    return {k: _subset(printed[k], v) if isinstance(v, dict) else printed[k] for k, v in expected.items()}


@pytest.mark.parametrize(("args", "expected"), CASES, ids=[c[0][0] for c in CASES])
def test_print_config_shows_the_command_flags(tmp_path: Path, args: list[str], expected: dict) -> None:
    out = CliRunner().invoke(cli, ["--home", str(tmp_path), *args, "--print-config", "--json"])
    assert out.exit_code == 0, out.output
    assert _subset(json.loads(out.output), expected) == expected
    assert not any(tmp_path.iterdir()), "--print-config must not run the command"


def test_a_flag_beats_set_and_a_bad_flag_value_names_the_key(tmp_path: Path) -> None:
    out = CliRunner().invoke(cli, ["--home", str(tmp_path), "train", "--set", "seed=1", "--seed", "2",
                                   "--print-config", "--json"])
    assert json.loads(out.output)["seed"] == 2
    bad = CliRunner().invoke(cli, ["--home", str(tmp_path), "train", "--method", "nope", "--print-config"])
    assert bad.exit_code != 0
    assert "method" in bad.output + str(bad.exception)


def test_no_retrieval_left_out_keeps_the_config_files_value(tmp_path: Path) -> None:
    toml = tmp_path / "h.toml"
    toml.write_text("[hints]\nretrieval = false\n")
    out = CliRunner().invoke(cli, ["--home", str(tmp_path), "gen-hints", "--config", str(toml), "--print-config",
                                   "--json"])
    assert json.loads(out.output)["retrieval"] is False
    out = CliRunner().invoke(cli, ["--home", str(tmp_path), "gen-hints", "--print-config", "--json"])
    assert json.loads(out.output)["retrieval"] is True
