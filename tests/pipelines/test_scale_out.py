"""Scale-out: ``--shard i/n`` parts merged with ``hcrmp-data merge``, ``--jobs`` and ``--engine ray`` give the
artifacts of a plain local run, id for id and byte for byte."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli
from hcrmp_data.errors import ConfigError
from hcrmp_data.pipelines import load_profile, plan
from hcrmp_data.pipelines.runner import Shard
from hcrmp_data.store import Store

ROOT = Path(__file__).resolve().parents[2]
# two training cells, so that two shards each own one; toy budgets
PROFILE = f'''
[pipeline]
name = "scale-out-test"
stages = ["build-kb", "rollout", "gen-hints", "train", "top-up", "eval", "report"]

[kb]
corpus = "{ROOT / "kb"}"
embedder = "hash"

[rollout]
scenarios = ["trilemma", "merging"]
densities = ["medium"]
episodes = 1
workers = 1

[hints]
samples = 1

[train]
methods = ["ppo", "hcrmp"]
scenarios = ["trilemma", "merging"]
densities = ["medium"]
steps = 64
semantic_embedder = "hash"
scm = {{ preseed = true }}

[train.ppo]
n_envs = 2
n_steps = 32
minibatch_size = 64
n_epochs = 1
network = {{ frames = 2, hidden_sizes = [16], gru_size = 16 }}

[eval]
episodes = 1
bootstrap = 100
workers = 1

[report]
renders = 0
dpi = 40
'''


def _invoke(home: Path, *args: str) -> dict[str, Any]:
    result = CliRunner().invoke(cli, ["--home", str(home), *args, "--json"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def profile_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("profile") / "scale-out-test.toml"
    path.write_text(PROFILE)
    return path


@pytest.fixture(scope="module")
def merged(profile_file: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("shards")
    first = _invoke(root / "s1", "repro", "--profile", str(profile_file), "--shard", "1/2", "--jobs", "2")
    second = _invoke(root / "s2", "repro", "--profile", str(profile_file), "--shard", "2/2")
    copied = _invoke(root / "all", "merge", str(root / "s1"), str(root / "s2"))
    again = _invoke(root / "all", "merge", str(root / "s1"), str(root / "s2"))
    final = CliRunner().invoke(cli, ["--home", str(root / "all"), "repro", "--profile", str(profile_file), "--json"],
                               catch_exceptions=False)
    assert final.exit_code == 0, final.output
    return {"root": root, "shards": (first, second), "copied": copied, "again": again,
            "final": json.loads(final.stdout), "stderr": final.stderr}


def test_shards_split_by_training_cell_and_leave_the_report(profile_file: Path, merged: dict[str, Any]) -> None:
    profile, _ = load_profile(str(profile_file))
    first, second = merged["shards"]
    assert first["report"] is None and second["report"] is None
    cell_stages = ("train/", "top-up/", "eval/")
    for doc, shard, cell in ((first, Shard(1, 2), "/trilemma/medium"), (second, Shard(2, 2), "/merging/medium")):
        mine = [s for s in doc["artifacts"] if s.startswith(cell_stages)]
        assert mine == [s for s, _ in plan(profile, shard) if s.startswith(cell_stages)]
        assert {"train", "eval"} <= {s.split("/")[0] for s in mine}
        assert all(f"{cell}/" in f"{s}/" for s in mine), mine
    shared = {s: a for s, a in first["artifacts"].items() if not s.startswith(("train/", "eval/", "top-up/"))}
    assert shared == {s: second["artifacts"][s] for s in shared}  # the shared stages: the same ids on both
    planned = {s for s, _ in plan(profile)}
    assert set(first["artifacts"]) | set(second["artifacts"]) == planned - {"report"}


def test_merge_copies_once_and_the_plain_run_only_writes_the_report(merged: dict[str, Any]) -> None:
    home = merged["root"] / "all"
    first, second = merged["shards"]
    every = set(first["artifacts"].values()) | set(second["artifacts"].values())
    assert set(merged["copied"]["copied"]) == every and not merged["copied"]["differs"]
    assert merged["again"]["copied"] == [] and set(merged["again"]["same"]) == every
    final = merged["final"]
    assert {s: a for s, a in final["artifacts"].items() if s != "report"} == {**first["artifacts"],
                                                                              **second["artifacts"]}
    assert merged["stderr"].count("exists, skipped") == len(final["artifacts"]) - 1
    assert Path(final["report"]).is_file()
    report = _invoke(home, "verify", str(home))
    assert report["ok"]


def test_ray_engine_writes_the_bytes_of_a_local_run(profile_file: Path, merged: dict[str, Any],
                                                    tmp_path: Path) -> None:
    pytest.importorskip("ray")
    doc = _invoke(tmp_path, "repro", "--profile", str(profile_file), "--engine", "ray")
    assert doc["artifacts"] == merged["final"]["artifacts"]
    local, ray_store = Store(merged["root"] / "all"), Store(tmp_path)
    for aid in doc["artifacts"].values():
        assert ray_store.open(aid).manifest["content_hash"] == local.open(aid).manifest["content_hash"], aid


def test_bad_shard_and_engine_options_are_errors(profile_file: Path) -> None:
    for text in ("0/2", "3/2", "1", "a/b"):
        with pytest.raises(ConfigError, match="--shard"):
            Shard.parse(text)
    result = CliRunner().invoke(cli, ["repro", "--profile", str(profile_file), "--ray-address", "auto"])
    assert result.exit_code != 0 and "--engine ray" in str(result.exception)


def test_merge_refuses_a_damaged_artifact(merged: dict[str, Any], tmp_path: Path) -> None:
    import os
    import shutil

    src = tmp_path / "src"
    shutil.copytree(merged["root"] / "s1", src)
    store = Store(src)
    victim = store.list("rollout")[0]
    table = next(victim.path.rglob("*.parquet"))
    os.chmod(table.parent, 0o755)
    os.chmod(table, 0o644)
    table.write_bytes(table.read_bytes()[:-10])
    result = CliRunner().invoke(cli, ["--home", str(tmp_path / "dst"), "merge", str(src)])
    assert result.exit_code != 0 and victim.id in str(result.exception)
    assert not Store(tmp_path / "dst").exists(victim.id)
