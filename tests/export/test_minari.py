"""export-minari: a rollout as a Minari dataset, read back with Minari's own reader."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from hcrmp_data import __version__
from hcrmp_data.cli import cli, main
from hcrmp_data.errors import HcrmpError
from hcrmp_data.store import open_artifact

from .conftest import ExportHome

minari = pytest.importorskip("minari")

from hcrmp_data.export import minari_dataset as md  # noqa: E402  (after the importorskip)


@dataclasses.dataclass(frozen=True)
class Exported:
    result: md.MinariResult
    dataset: object  # minari.MinariDataset


@pytest.fixture(scope="module")
def exported(export_home: ExportHome, tmp_path_factory: pytest.TempPathFactory) -> Exported:
    root = tmp_path_factory.mktemp("minari-root")
    result = md.export_minari(export_home.home, export_home.rollout, out=root)
    return Exported(result, minari.MinariDataset(result.path))


def _rollout_tables(home: Path, rollout: str) -> tuple[list[dict], dict[int, dict[str, np.ndarray]]]:
    art = open_artifact(rollout, home=home)
    episodes = sorted(art.table("episodes").to_pylist(), key=lambda r: r["episode"])
    steps = art.table("steps").sort_by([("episode", "ascending"), ("step", "ascending")])
    per: dict[int, dict[str, np.ndarray]] = {}
    for row in episodes:
        part = steps.filter(np.asarray(steps.column("episode").to_numpy()) == row["episode"])
        cols = {n: np.asarray(part.column(n).to_numpy(zero_copy_only=False)) for n in part.column_names if n != "obs"}
        cols["obs"] = np.stack(part.column("obs").to_numpy(zero_copy_only=False)).astype(np.float32)
        per[row["episode"]] = cols
    return episodes, per


def _error_line(capsys: pytest.CaptureFixture[str], args: list[str]) -> str:
    """The CLI's one stderr line for a failing command (exit status 1, no traceback)."""
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err
    return err


def test_episodes_are_the_rollouts(exported: Exported, export_home: ExportHome) -> None:
    episodes, steps = _rollout_tables(export_home.home, export_home.rollout)
    ds = exported.dataset
    assert ds.total_episodes == len(episodes) == exported.result.episodes == 2
    assert ds.total_steps == sum(len(s["step"]) for s in steps.values()) == exported.result.steps
    space = ds.observation_space
    for i, row in enumerate(episodes):
        ep, st = ds[i], steps[row["episode"]]
        n = row["steps"]
        assert len(ep) == n == len(st["step"])
        assert ep.observations.shape == (n + 1, 104) and ep.observations.dtype == np.float32
        np.testing.assert_array_equal(ep.observations[:-1], st["obs"])
        final = ep.observations[-1]
        assert np.isfinite(final).all() and space.contains(final)
        assert not np.array_equal(final, ep.observations[-2])  # the ego moved in the last step
        np.testing.assert_array_equal(ep.actions, np.stack([st["action_throttle"], st["action_steer"]], axis=1))
        assert ep.actions.dtype == np.float32
        np.testing.assert_array_equal(ep.rewards, st["reward"])
        np.testing.assert_array_equal(ep.terminations, st["terminated"])
        np.testing.assert_array_equal(ep.truncations, st["truncated"])
        ends = ep.terminations | ep.truncations
        assert ends[-1] and not ends[:-1].any()
        for c in md.REWARD_COMPONENTS:
            info = ep.infos[f"reward_{c}"]
            assert len(info) == n + 1 and np.isnan(info[0])
            np.testing.assert_array_equal(info[1:], st[f"reward_{c}"].astype(np.float64))


def test_spaces_seeds_and_metadata(exported: Exported, export_home: ExportHome, tmp_path: Path) -> None:
    ds = exported.dataset
    art = open_artifact(export_home.rollout, home=export_home.home)
    env = ds.recover_environment(log_dir=str(tmp_path))  # the env spec names the registered env and its density
    try:
        assert ds.observation_space == env.observation_space and ds.action_space == env.action_space
        assert env.unwrapped.scenario == "trilemma" and env.unwrapped.density == "medium"
    finally:
        env.close()
    episodes = sorted(art.table("episodes").to_pylist(), key=lambda r: r["episode"])
    meta = list(ds.storage.get_episode_metadata(range(ds.total_episodes)))
    assert [m["seed"] for m in meta] == [r["seed"] for r in episodes]
    assert [(m["hcrmp_episode"], m["sumo_seed"], m["outcome"]) for m in meta] == [
        (r["episode"], r["sumo_seed"], r["outcome"]) for r in episodes]
    metadata = ds.storage.metadata
    assert metadata["dataset_id"] == exported.result.dataset_id == "hcrmp/trilemma-medium-v0"
    assert metadata["hcrmp_rollout"] == art.id
    assert metadata["hcrmp_rollout_content_hash"] == art.manifest["content_hash"]
    assert metadata["hcrmp_data_version"] == __version__ and metadata["hcrmp_final_observation"] == "replay"
    assert art.id in metadata["description"] and metadata["algorithm_name"] == "scripted"
    assert exported.result.path == exported.result.root / "hcrmp" / "trilemma-medium-v0" / "data"
    assert not [p for p in exported.result.root.iterdir() if p.name.startswith(".tmp")]  # temp folder removed


def test_load_dataset_by_id(exported: Exported, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(exported.result.root))
    ds = minari.load_dataset(exported.result.dataset_id)
    assert ds.total_steps == exported.result.steps
    assert exported.result.dataset_id in minari.list_local_datasets()


def test_cli_json_rerun_refusal_and_force(export_home: ExportHome, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    base = ["--home", str(export_home.home), "export-minari"]

    def run_json(*args: str) -> dict:
        res = CliRunner().invoke(cli, [*base, *args, "--out", str(tmp_path), "--json"], catch_exceptions=False)
        assert res.exit_code == 0, res.output
        return json.loads(res.output)

    doc = run_json(export_home.bare_rollout, "--final-obs", "nan")
    assert {"dataset_id", "path", "episodes", "steps"} <= set(doc) and doc["created"] is True
    assert doc["dataset_id"] == "hcrmp/occluded-pedestrian-high-v0" and doc["episodes"] == 1
    ds = minari.MinariDataset(doc["path"])
    assert ds.total_steps == doc["steps"] and np.isnan(ds[0].observations[-1]).all()
    assert ds.storage.metadata["hcrmp_final_observation"] == "nan"
    assert run_json(export_home.bare_rollout, "--final-obs", "nan")["created"] is False  # the same: left alone

    other = [export_home.rollout, "--dataset-id", doc["dataset_id"], "--final-obs", "nan", "--out", str(tmp_path)]
    err = _error_line(capsys, [*base, *other])
    assert "--force" in err and "hcrmp/occluded-pedestrian-high-v1" in err and export_home.bare_rollout in err
    assert run_json(*other[:-2], "--force")["created"] is True
    assert minari.MinariDataset(doc["path"]).storage.metadata["hcrmp_rollout"] == export_home.rollout


def test_errors(export_home: ExportHome, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(HcrmpError, match="rollout-0000"):
        md.export_minari(export_home.home, "rollout-0000", out=tmp_path)
    base = ["--home", str(export_home.home), "export-minari"]
    assert "rollout-0000" in _error_line(capsys, [*base, "rollout-0000", "--out", str(tmp_path)])
    with pytest.raises(HcrmpError, match="not a rollout"):
        md.export_minari(export_home.home, export_home.hints, out=tmp_path)
    for bad in ("trilemma-v0", "hcrmp/trilemma", "hcrmp/../x-v0"):
        with pytest.raises(HcrmpError, match="--dataset-id"):
            md.export_minari(export_home.home, export_home.rollout, out=tmp_path, dataset_id=bad)
    monkeypatch.setitem(sys.modules, "minari", None)  # as if the extra were not installed
    with pytest.raises(HcrmpError, match=r"pip install 'hcrmp-data\[minari\]'"):
        md.export_minari(export_home.home, export_home.rollout, out=tmp_path)
    assert "install the minari extra" in _error_line(capsys, [*base, export_home.rollout, "--out", str(tmp_path)])
    assert not list(tmp_path.iterdir())  # nothing written by any of these


def test_replay_refuses_a_divergent_episode(export_home: ExportHome) -> None:
    art = open_artifact(export_home.bare_rollout, home=export_home.home)
    (episode,) = md._read_episodes(art)
    obs = episode.obs.copy()
    obs[3, 0] += 0.5
    with pytest.raises(HcrmpError, match=r"episode 0 .*observation of step 3.*--final-obs nan"):
        md._replay_finals(export_home.home, art.id, "occluded_pedestrian", "high",
                          [dataclasses.replace(episode, obs=obs)])
