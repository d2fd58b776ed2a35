"""``hcrmp-data train`` / ``eval`` end to end on SUMO, tiny budgets: determinism, errors, hostile files.

One module fixture builds the inputs once (hash-embedder KB, a 1-episode scripted rollout at low
density, surrogate hints with and without retrieval); each test trains in its own copy of that home.
"""

from __future__ import annotations

import importlib.util
import json
import os
import pickle
import shutil
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli, main

TINY = ["--scenario", "overtaking", "--density", "low", "--steps", "128", "--seed", "0", "--envs", "2",
        "--set", "ppo.n_steps=64", "--set", "ppo.minibatch_size=64", "--set", "ppo.n_epochs=2",
        "--set", "ppo.network.gru_size=16", "--set", "ppo.network.frames=2"]


def with_option(args: list[str], flag: str, value: str) -> list[str]:
    """``args`` with ``flag``'s value replaced."""
    out = list(args)
    out[out.index(flag) + 1] = value
    return out


def invoke(home: Path, *args: str) -> dict[str, Any]:
    result = CliRunner().invoke(cli, ["--home", str(home), *args, "--json"])
    assert result.exit_code == 0, (result.output, result.exception)
    return json.loads(result.stdout)


def error_of(home: Path, capsys: pytest.CaptureFixture[str], *args: str) -> str:
    """The one-line stderr of a failing command run through ``main`` (what a user sees)."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["--home", str(home), *args])
    assert exc.value.code == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    home = tmp_path_factory.mktemp("base")
    kb = invoke(home, "build-kb", "--embedder", "hash")["artifact"]
    rollout = invoke(home, "rollout", "--scenario", "overtaking", "--density", "low", "--episodes", "1",
                     "--seed", "0")["artifact"]
    hints = invoke(home, "gen-hints", "--conditions", rollout, "--kb", kb, "--samples", "2")["artifact"]
    plain = invoke(home, "gen-hints", "--conditions", rollout, "--samples", "2", "--no-retrieval")["artifact"]
    return {"home": home, "kb": kb, "hints": hints, "plain": plain}


def copy_home(base: dict[str, Any], target: Path) -> Path:
    shutil.copytree(base["home"], target)
    for root, dirs, files in os.walk(target):
        for name in dirs + files:
            os.chmod(Path(root) / name, 0o755 if name in dirs else 0o644)
    return target


@pytest.fixture(scope="module")
def trained(base: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    home = copy_home(base, tmp_path_factory.mktemp("a") / "home")
    doc = invoke(home, "train", "--method", "hcrmp", "--hints", base["hints"], *TINY)
    return {"home": home, **doc}


def test_train_json_and_artifact_contents(trained: dict[str, Any], base: dict[str, Any]) -> None:
    from hcrmp_data.store import open_artifact

    assert set(trained) == {"home", "artifact", "path", "sha256", "created", "summary"}
    assert trained["sha256"].startswith("sha256:") and trained["created"]
    art = open_artifact(trained["artifact"], trained["home"])
    assert art.kind == "checkpoint" and art.inputs == (base["hints"], base["kb"])
    assert {"curve", "lookups", "misses"} <= set(art.tables)
    paths = {f["path"] for f in art.files}
    assert {"policy/model.safetensors", "policy/config.json", "policy/state.json", "curve.png", "layout.json"} <= paths
    assert not any(p.startswith("run/") for p in paths)  # the per-update scratch is gone
    assert "policy/checkpoint.json" in paths and not any(p.endswith("manifest.json") for p in paths)
    from hcrmp_data.store import Store
    from hcrmp_data.store.verify import verify

    report = verify(str(trained["home"] / "artifacts"), Store(trained["home"]))  # a directory scan
    assert report.ok and len(report.checks) == len(Store(trained["home"]).list())  # only real artifacts
    curve = art.table("curve").to_pylist()
    assert [r["update"] for r in curve] == [1] and "steps_per_s" not in curve[0]
    assert 0.0 <= curve[0]["hint_delivered"] <= 1.0
    shares = trained["summary"]["scm"]["shares"]
    assert sum(shares.values()) == pytest.approx(1.0)
    if importlib.util.find_spec("tensorboard") is None:
        assert "not installed" in trained["summary"]["tensorboard"]
    else:  # the tensorboard extra (make installs it): event files beside the store, never in the artifact
        assert "written to" in trained["summary"]["tensorboard"]
        assert list((trained["home"] / "tensorboard" / trained["artifact"]).glob("events.out.tfevents.*"))
    assert list((trained["home"] / "logs").glob("sumo-*.log"))  # SUMO's messages went under --home
    misses = art.table("misses")
    assert set(misses.column_names) >= {"condition_json", "count"}
    topped = invoke(trained["home"], "gen-hints", "--top-up", trained["artifact"], "--samples", "2")
    assert topped["summary"]["new_conditions"] == misses.num_rows  # gen-hints --top-up reads the misses
    # evaluated on another scenario, every condition is new: top up from the eval's misses, then replay
    plain = invoke(trained["home"], "eval", "--checkpoint", trained["artifact"], "--episodes", "1",
                   "--scenario", "merging")
    base_hints = next(i for i in art.inputs if i.startswith("hints-"))
    from hcrmp_data.store import open_artifact

    missed = {r["prompt_hash"] for r in open_artifact(plain["artifact"], trained["home"]).table("misses").to_pylist()}
    assert missed
    topped = invoke(trained["home"], "gen-hints", "--top-up", plain["artifact"], "--hints", base_hints,
                    "--samples", "2")
    replayed = invoke(trained["home"], "eval", "--checkpoint", trained["artifact"], "--episodes", "1",
                      "--scenario", "merging", "--replay-hints", topped["artifact"])
    ev = open_artifact(replayed["artifact"], trained["home"])
    assert ev.config["replay_hints"] == {base_hints: topped["artifact"]}
    assert topped["artifact"] in ev.inputs and replayed["artifact"] != plain["artifact"]
    bank = {r["prompt_hash"] for r in open_artifact(topped["artifact"], trained["home"]).table("hints").to_pylist()}
    assert missed <= bank
    still = {r["prompt_hash"] for r in ev.table("misses").to_pylist()}
    assert not still & bank  # a condition the top-up answered is never a miss again


def test_same_command_same_bytes_whatever_the_worker_count(trained: dict[str, Any], base: dict[str, Any],
                                                           tmp_path: Path) -> None:
    home = copy_home(base, tmp_path / "b")
    again = invoke(home, "train", "--method", "hcrmp", "--hints", base["hints"], *TINY, "--workers", "1")
    assert (again["artifact"], again["sha256"]) == (trained["artifact"], trained["sha256"])
    ev1 = invoke(trained["home"], "eval", "--checkpoint", trained["artifact"], "--episodes", "2")
    ev2 = invoke(home, "eval", "--checkpoint", trained["artifact"], "--episodes", "2", "--workers", "2")
    assert (ev1["artifact"], ev1["sha256"]) == (ev2["artifact"], ev2["sha256"])
    row = ev1["metrics"][0]
    assert row["method"] == "hcrmp" and row["ci"] == "episodes" and row["episodes"] == 2
    assert {"SR", "CR", "AS", "TD", "TS", "SV", "AV", "SR_lo", "AV_hi"} <= set(row)
    out = Path(ev1["path"])
    assert (out / "metrics.md").read_text().startswith("| method |")
    assert (out / "metrics.csv").read_text().splitlines()[0].startswith("method,")
    from hcrmp_data.store import open_artifact

    eps = open_artifact(ev1["artifact"], trained["home"]).table("episodes").to_pylist()
    assert all(e["seed"] >= 2**31 for e in eps) and [e["episode"] for e in eps] == [0, 1]


def test_bad_inputs_are_one_line_errors(base: dict[str, Any], tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    from hcrmp_data.store import ArtifactSpec, Store

    home = copy_home(base, tmp_path / "c")
    assert "unknown method" in error_of(home, capsys, "train", "--method", "dqn", *TINY)
    assert "not hints" in error_of(home, capsys, "train", "--method", "hcrmp", "--hints", base["kb"], *TINY)
    assert "--no-retrieval" in error_of(home, capsys, "train", "--method", "hcrmp-no-csa", "--hints", base["hints"],
                                        *TINY)
    assert "hcrmp-no-csa" in error_of(home, capsys, "train", "--method", "hcrmp", "--hints", base["plain"], *TINY)
    assert "--hints" in error_of(home, capsys, "train", "--method", "hcrmp", *TINY)
    assert "llm-reward option" in error_of(home, capsys, "train", "--method", "hcrmp", "--hints", base["hints"],
                                           "--iterations", "5", *TINY)
    assert "--workers 3" in error_of(home, capsys, "train", "--method", "ppo", *TINY, "--workers", "3")
    future, _ = Store(home).build(ArtifactSpec(kind="hints", format_version=2, impl_version=1, config={"v": 2}),
                                  lambda w: w.write_json("x.json", {}))
    assert "format version 2" in error_of(home, capsys, "train", "--method", "hcrmp", "--hints", future.id, *TINY)
    assert "not a checkpoint" in error_of(home, capsys, "eval", "--checkpoint", base["hints"])
    for version, expected in ((2, "observation layout"), (1, "format version 1")):
        fake, _ = Store(home).build(
            ArtifactSpec(kind="checkpoint", format_version=version, impl_version=1,
                         config={"method": "hcrmp", "max_agents": 10, "scenario": "overtaking", "density": "low"}),
            lambda w: w.write_json("layout.json", {"method": "hcrmp", "obs_dim": 107, "hint_features": ["lambda"]}))
        assert expected in error_of(home, capsys, "eval", "--checkpoint", fake.id)


def test_tampered_or_hostile_checkpoint_never_runs(trained: dict[str, Any], base: dict[str, Any], tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    home = copy_home({"home": trained["home"]}, tmp_path / "d")
    art = home / "artifacts" / "checkpoint" / trained["artifact"]
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self) -> tuple[Any, ...]:
            return (open, (str(marker), "w"))

    (art / "policy" / "model.safetensors").write_bytes(pickle.dumps(Evil()))
    err = error_of(home, capsys, "eval", "--checkpoint", trained["artifact"], "--episodes", "1")
    assert "policy/model.safetensors" in err and trained["artifact"] in err
    assert not marker.exists()
    # even past the store's hash check, the loader refuses the pickle without running it
    from hcrmp_data.rl.checkpoint import CheckpointError
    from hcrmp_data.rl.policy import load_policy

    with pytest.raises(CheckpointError):
        load_policy(art)
    assert not marker.exists()


def test_vlm_reward_and_mc_ppo_train(base: dict[str, Any], tmp_path: Path) -> None:
    home = copy_home(base, tmp_path / "e")
    vlm = invoke(home, "train", "--method", "vlm-reward", "--set", "semantic_embedder=hash", *TINY)
    mc = invoke(home, "train", "--method", "mc-ppo", "--hints", base["hints"], *TINY)  # --hints unused: a note
    assert vlm["summary"]["method"] == "vlm-reward" and vlm["summary"]["hints"] is None
    assert mc["summary"]["paper_row"] == "" and mc["artifact"] != vlm["artifact"]


def test_one_env_methods_and_two_seed_eval(trained: dict[str, Any], base: dict[str, Any],
                                                 tmp_path: Path) -> None:
    home = copy_home({"home": trained["home"]}, tmp_path / "f")
    one_env = with_option(with_option(TINY, "--envs", "1"), "--steps", "64")  # the learner in the env's worker
    llm = invoke(home, "train", "--method", "llm-reward", "--hints", base["hints"], *one_env)
    cur0 = invoke(home, "train", "--method", "curriculum-ppo", *one_env)
    cur1 = invoke(home, "train", "--method", "curriculum-ppo", *with_option(one_env, "--seed", "1"))
    assert llm["summary"]["scm"]["lookups"] > 0 and cur0["summary"]["paper_row"] == "E2ECLA"
    ev = invoke(home, "eval", "--checkpoint", cur0["artifact"], "--checkpoint", cur1["artifact"],
                "--checkpoint", trained["artifact"], "--episodes", "1", "--workers", "2")
    rows = {r["method"]: r for r in ev["metrics"]}
    assert rows["curriculum-ppo"]["seeds"] == 2 and rows["curriculum-ppo"]["ci"] == "seeds+episodes"
    assert rows["hcrmp"]["ci"] == "episodes" and rows["hcrmp"]["paper_row"] == "HCRMP"


def test_llm_reward_reflection_rounds_version_the_hints(base: dict[str, Any], tmp_path: Path) -> None:
    from hcrmp_data.store import open_artifact

    home = copy_home(base, tmp_path / "g")
    args = with_option(with_option(TINY, "--envs", "1"), "--steps", "64")
    doc = invoke(home, "train", "--method", "llm-reward", "--hints", base["hints"], "--iterations", "1", *args)
    rounds = doc["summary"]["rounds"]
    assert [r["round"] for r in rounds] == [0, 1] and rounds[0]["hints"] == base["hints"]
    revised = open_artifact(rounds[1]["hints"], home)
    assert revised.kind == "hints" and revised.inputs[:2] == (base["hints"], rounds[0]["checkpoint"])
    assert revised.config["reflection"]["round"] == 1 and doc["artifact"] == rounds[1]["checkpoint"]
    reflection = revised.config["reflection"]
    assert reflection["backend"] == "surrogate" and reflection["status"] == "ok"  # the backend answered
    assert set(reflection["factors"]) == {"safety", "efficiency", "comfort"} and reflection["prompt_sha256"]
    final = open_artifact(doc["artifact"], home)
    assert final.inputs[0] == revised.id  # the last round trained on the revised version


def test_a_hint_checkpoint_rolls_out_with_its_hints_and_renders(trained: dict[str, Any], base: dict[str, Any],
                                                                  tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """``rollout --policy`` of an hcrmp checkpoint acts on the observation its evaluation gives it (raw + ASR +
    lambda through the Semantic Cache), records the raw one, and ``render`` draws the episode."""
    import numpy as np
    import pyarrow.parquet as pq

    from hcrmp_data.rl.envs import EnvSpec, HintEnv
    from hcrmp_data.rl.policy import MeanPolicy, load_policy
    from hcrmp_data.rollout.build import episode_seed
    from hcrmp_data.sim import make_env
    from hcrmp_data.sim.observation import obs_size
    from hcrmp_data.store import open_artifact

    home = copy_home({"home": trained["home"]}, tmp_path / "h")
    args = ["rollout", "--policy", trained["artifact"], "--scenario", "overtaking", "--density", "low",
            "--episodes", "1", "--seed", "3"]
    doc = invoke(home, *args)
    rollout = open_artifact(doc["artifact"], home)
    assert rollout.inputs == (trained["artifact"], base["hints"])  # the hints are an input: another version, another id
    assert invoke(home, *args)["created"] is False
    steps = pq.read_table(rollout.path / "steps.parquet").to_pylist()
    assert len(steps[0]["obs"]) == obs_size(10)

    ckpt = open_artifact(trained["artifact"], home)  # the same episode, stepped here as evaluation would
    spec = EnvSpec("hcrmp", "overtaking", "low", 3, hints=str(open_artifact(base["hints"], home).path),
                   home=str(home), cache=dict(ckpt.config["scm"]), cache_per_episode=True)
    env = HintEnv(make_env("overtaking", "low", log_dir=tmp_path / "logs"), spec)
    policy = MeanPolicy(load_policy(ckpt.path))
    obs, _ = env.reset(options={"episode_seed": episode_seed(3, 0), "density": "low", "episode": 0})
    try:
        for row in steps[:40]:
            action = policy(obs)
            assert np.allclose(obs[:obs_size(10)], row["obs"]) and np.allclose(action, [row["action_throttle"],
                                                                                        row["action_steer"]])
            obs, *_ = env.step(action)
    finally:
        env.close()

    png = invoke(home, "render", doc["artifact"], "--episode", "0", "--out", str(tmp_path / "ep.png"))
    assert Path(png["path"]).stat().st_size > 10_000
    err = error_of(home, capsys, "rollout", "--policy", str(ckpt.path), "--episodes", "1")
    assert "reads hints" in err and "artifact id" in err


def test_critic_values_replays_the_episodes_eval_scores(trained: dict[str, Any], tmp_path: Path) -> None:
    """``benchmarks/critic_values.py`` reads the critics along the very episodes ``eval`` scored: same outcomes,
    one finite value per critic."""
    import math
    from collections import Counter

    import pyarrow.parquet as pq

    from hcrmp_data.names import COMPONENTS
    from hcrmp_data.store import open_artifact

    home = copy_home({"home": trained["home"]}, tmp_path / "v")
    ev = invoke(home, "eval", "--checkpoint", trained["artifact"], "--episodes", "2", "--workers", "1")
    episodes = pq.read_table(open_artifact(ev["artifact"], home).path / "episodes.parquet").to_pylist()
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "critic_values.py"
    spec = importlib.util.spec_from_file_location("critic_values", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    row = module.critic_values(home, trained["artifact"], 2)
    assert row["outcomes"] == dict(Counter(e["outcome"] for e in episodes))
    assert row["steps"] == [e["steps"] for e in sorted(episodes, key=lambda e: e["episode"])]
    assert set(row["value_at_start"]) == set(COMPONENTS)
    assert all(math.isfinite(v) for v in row["value_at_start"].values())
    assert 0.0 <= row["standing_step_share"] <= 1.0 and len(row["first_standing_s"]) == 2
