"""The store commands through click: text, --json shapes, exit codes, and the config options."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import click
import pyarrow as pa
import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli
from hcrmp_data.cli._common import config_options, dumps_toml, emit_artifact, json_option, resolve_config
from hcrmp_data.config import load_toml
from hcrmp_data.errors import ConfigError, HcrmpError
from hcrmp_data.store import ArtifactSpec, ArtifactWriter, Column, Store, TableSchema, register_schema
from hcrmp_data.store.schema import _REGISTRY


def _steps(writer: ArtifactWriter) -> None:
    writer.write_table("steps", pa.table({"episode": pa.array([1, 0], pa.int32()), "speed": [2.5, 1.0]}))
    writer.write_bytes("policy.bin", b"\x00" * 64)
    writer.set_summary({"episodes": 2})


@pytest.fixture
def home(tmp_path: Path) -> Path:
    return tmp_path / "home"


@pytest.fixture
def built(home: Path) -> dict[str, str]:
    store = Store(home)
    # Kinds no area registers a schema for, so the tests own the registry entries they touch.
    kb, _ = store.build(ArtifactSpec("clitest_kb", 1, 1, {"dim": 4}, determinism="exact"), _steps)
    ro, _ = store.build(ArtifactSpec("clitest_rollout", 1, 1, {"seed": 3}, inputs=(kb.id,)), _steps)
    return {"kb": kb.id, "rollout": ro.id}


def run(home: Path, *args: str) -> tuple[int, str, BaseException | None]:
    result = CliRunner().invoke(cli, ["--home", str(home), *args])
    return result.exit_code, result.output, result.exception


def test_ls_text_and_json(home: Path, built: dict[str, str]) -> None:
    code, out, _ = run(home, "ls")
    assert code == 0 and out.splitlines()[0].split() == ["ID", "CREATED", "SIZE", "ROWS", "INPUTS"]
    assert built["kb"] in out and "steps=2" in out
    code, out, _ = run(home, "ls", "--json")
    listing = json.loads(out)
    assert code == 0 and isinstance(listing, list) and len(listing) == 2
    assert set(listing[0]) == {
        "artifact",
        "kind",
        "path",
        "created",
        "format_version",
        "impl_version",
        "determinism",
        "bytes",
        "rows",
        "inputs",
        "content_hash",
    }
    code, out, _ = run(home, "ls", "clitest_rollout", "--json")
    [only] = json.loads(out)
    assert (
        only["artifact"] == built["rollout"]
        and only["inputs"] == [built["kb"]]
        and only["rows"] == {"steps": 2}
    )
    assert json.loads(run(home, "ls", "eval", "--json")[1]) == []


def test_show_text_and_json(home: Path, built: dict[str, str]) -> None:
    code, out, _ = run(home, "show", built["rollout"][:-3])
    assert code == 0 and "lineage:" in out and f"└─ {built['kb']}" in out and "seed = 3" in out
    doc = json.loads(run(home, "show", built["rollout"], "--json")[1])
    assert {"artifact", "path", "kind", "bytes", "files", "lineage", "manifest"} <= set(doc)
    assert doc["lineage"]["inputs"][0]["artifact"] == built["kb"] and doc["lineage"]["inputs"][0]["present"]
    assert doc["bytes"] == sum(f["bytes"] for f in doc["files"]) and doc["manifest"]["summary"] == {
        "episodes": 2
    }
    code, _, exc = run(home, "show", "rollout-ffff")
    assert code == 1 and isinstance(exc, HcrmpError) and "hcrmp-data ls" in str(exc)


def test_describe_registered_and_inferred(home: Path, built: dict[str, str]) -> None:
    register_schema(
        "clitest_rollout",
        TableSchema(
            "steps",
            [
                Column("episode", "int32", None, "episode index"),
                Column("speed", "double", "m/s", "ego speed", "ego"),
            ],
            "one row per step",
        ),
    )
    try:
        doc = json.loads(run(home, "describe", "clitest_rollout", "--json")[1])
        assert doc["source"] == "registered" and doc["artifact"] == built["rollout"]
        [table] = doc["tables"]
        assert table["rows"] == 2 and table["columns"][1] == {
            "name": "speed",
            "type": "double",
            "unit": "m/s",
            "description": "ego speed",
            "frame": "ego",
        }
        code, out, _ = run(home, "describe", "clitest_rollout")
        assert code == 0 and "m/s" in out and "one row per step" in out
    finally:
        _REGISTRY.pop("clitest_rollout", None)
    doc = json.loads(run(home, "describe", built["kb"], "--json")[1])
    assert (
        doc["kind"] == "clitest_kb"
        and doc["source"] == "artifact"
        and doc["tables"][0]["columns"][0]["type"] == "int32"
    )
    code, _, exc = run(home, "describe", "nosuchkind")
    assert code == 1 and "no schema registered for kind 'nosuchkind'" in str(exc)


def test_verify_json_exit_codes_and_lock(home: Path, built: dict[str, str], tmp_path: Path) -> None:
    lock = tmp_path / "hcrmp.lock.json"
    code, out, _ = run(home, "verify", "--write-lock", str(lock), "--json")
    doc = json.loads(out)
    assert code == 0 and doc["ok"] and doc["checked"] == 2 and doc["lock_written"] == str(lock)
    assert {"artifact", "ok", "determinism", "problems", "lock"} <= set(doc["artifacts"][0])
    doc = json.loads(run(home, "verify", "--lock", str(lock), "--json")[1])
    assert doc["lock"]["match"] == {"exact": [built["kb"]], "platform": [built["rollout"]]}

    policy = Store(home).open(built["rollout"]).path / "policy.bin"
    os.chmod(policy, 0o644)
    policy.write_bytes(b"\x01" * 64)
    code, out, exc = run(home, "verify", "--json")
    doc = json.loads(out)
    assert code == 1 and not doc["ok"]
    assert doc["failures"][0].startswith(f"{built['rollout']}: policy.bin: content hash differs")
    assert isinstance(exc, HcrmpError) and f"{built['rollout']}: policy.bin" in str(exc)
    code, out, _ = run(home, "verify", built["kb"])
    assert code == 0 and "all ok" in out


def test_errors_are_one_line_on_stderr(home: Path, built: dict[str, str]) -> None:
    policy = Store(home).open(built["kb"]).path / "policy.bin"
    os.chmod(policy, 0o644)
    policy.write_bytes(b"tampered")
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            "from hcrmp_data.cli import main; main()",
            "--home",
            str(home),
            "verify",
            built["kb"],
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith(
        f"error: verify failed: {built['kb']}: policy.bin"
    )


def test_gc_json(home: Path, built: dict[str, str]) -> None:
    store = Store(home)

    def crash(writer: ArtifactWriter) -> None:
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        store.build(ArtifactSpec("clitest_kb", 1, 1, {"dim": 5}), crash)
    code, out, _ = run(home, "ls")
    assert "1 unfinished build(s)" in out
    doc = json.loads(run(home, "gc", "--dry-run", "--json")[1])
    assert set(doc) == {
        "dry_run",
        "removed_temp",
        "busy_temp",
        "removed_artifacts",
        "roots",
        "kept",
        "freed_bytes",
    }
    assert doc["dry_run"] and len(doc["removed_temp"]) == 1 and store.temp_dirs()
    doc = json.loads(run(home, "gc", "--unreachable", "--no-keep-latest", "--keep", built["kb"], "--json")[1])
    assert [e["artifact"] for e in doc["removed_artifacts"]] == [built["rollout"]] and doc["kept"] == [
        built["kb"]
    ]
    assert not store.temp_dirs() and not store.exists(built["rollout"])
    code, _, exc = run(home, "gc", "--keep", built["kb"])
    assert code == 1 and "add --unreachable" in str(exc)


# -- config options shared by every stage command ------------------------------------------------------


@dataclasses.dataclass
class Ppo:
    lr: float = 3e-4  # learning rate
    epochs: int = 4  # update epochs per batch


@dataclasses.dataclass
class StageConfig:
    seed: int = 0  # run seed
    density: str = "low"  # traffic density
    scenarios: list[str] = dataclasses.field(default_factory=lambda: ["merge"])
    note: str | None = None
    ppo: Ppo = dataclasses.field(default_factory=Ppo)


def _stage_group(home: Path) -> click.Group:
    @click.group()
    def group() -> None:
        """Test group."""

    @group.command("build-thing")
    @config_options(StageConfig, section="thing")
    @json_option
    def build_thing(config: StageConfig, as_json: bool) -> None:
        spec = ArtifactSpec("thing", 1, 1, config)
        artifact, created = Store(home).build(spec, lambda w: w.write_json("config.json", spec.config))
        emit_artifact(artifact, created, as_json, seed=config.seed)

    return group


def test_config_file_overrides_and_print_config(home: Path, tmp_path: Path) -> None:
    group = _stage_group(home)
    config = tmp_path / "pipeline.toml"
    config.write_text('[thing]\nseed = 5\ndensity = "high"\n[thing.ppo]\nlr = 0.001\n')
    runner = CliRunner()
    result = runner.invoke(
        group, ["build-thing", "--config", str(config), "--set", "ppo.epochs=8", "--print-config"]
    )
    assert result.exit_code == 0, result.output
    printed = tmp_path / "printed.toml"
    printed.write_text(result.output)
    assert load_toml(printed) == {
        "seed": 5,
        "density": "high",
        "scenarios": ["merge"],
        "ppo": {"lr": 0.001, "epochs": 8},
    }
    assert "# note is unset" in result.output
    as_json = json.loads(runner.invoke(group, ["build-thing", "--print-config", "--json"]).output)
    assert as_json["ppo"] == {"lr": 3e-4, "epochs": 4} and as_json["note"] is None
    assert not Store(home).list(), "--print-config must not run the command"


def test_artifact_commands_print_the_convention_and_say_when_nothing_was_done(home: Path) -> None:
    group = _stage_group(home)
    runner = CliRunner()
    first = json.loads(runner.invoke(group, ["build-thing", "--set", "seed=2", "--json"]).output)
    assert set(first) == {"artifact", "path", "created", "seed"} and first["created"] is True
    second = runner.invoke(group, ["build-thing", "--set", "seed=2"])
    assert second.exit_code == 0 and "already exists" in second.output and "nothing to do" in second.output
    assert first["artifact"] in second.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--set", "sede=1"], "unknown key 'sede'; valid keys are: density, note, ppo, scenarios, seed"),
        (["--set", "ppo.lrr=1"], "--set.ppo: unknown key 'lrr'"),
        (["--set", "seed=high"], "--set.seed: expected an integer, got 'high'"),
        (["--set", "seed"], "expected KEY=VALUE"),
    ],
)
def test_unknown_or_invalid_config_keys_are_rejected(home: Path, args: list[str], message: str) -> None:
    result = CliRunner().invoke(_stage_group(home), ["build-thing", *args])
    assert result.exit_code == 1 and isinstance(result.exception, ConfigError)
    assert message in str(result.exception)
    assert not Store(home).list()


def test_unknown_key_in_config_file_names_the_file(tmp_path: Path) -> None:
    config = tmp_path / "bad.toml"
    config.write_text("seed = 1\ndensty = 'high'\n")
    with pytest.raises(ConfigError, match=r"bad.toml: unknown key 'densty'"):
        resolve_config(StageConfig, config)


def test_dumps_toml_round_trips_awkward_values(tmp_path: Path) -> None:
    data = {
        "a b": 'quote " and \\ and ünï',
        "inf": float("inf"),
        "nested": {"list": [1, 2.5, "x"], "t": True},
    }
    path = tmp_path / "x.toml"
    path.write_text(dumps_toml(data))
    assert load_toml(path) == data


def test_merge_by_kind_copies_only_those_kinds(home: Path, built: dict[str, str], tmp_path: Path) -> None:
    other = tmp_path / "other"
    code, out, _ = run(other, "merge", "--kind", "clitest_kb", str(home), "--json")
    assert code == 0 and json.loads(out)["copied"] == [built["kb"]]
    assert not Store(other).exists(built["rollout"])
    code, out, _ = run(other, "merge", str(home), "--json")
    assert code == 0 and json.loads(out) == {"copied": [built["rollout"]], "same": [built["kb"]], "differs": [],
                                             "filled": []}
