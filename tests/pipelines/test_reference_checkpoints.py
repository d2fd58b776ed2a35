"""The shipped ``checkpoints/``: a partial store that merges, verifies, matches the current profiles'
training ids (so a change to training invalidates it loudly) and evaluates without training, its
checkpoints pruned of their optimizer state."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli
from hcrmp_data.pipelines import load_profile
from hcrmp_data.pipelines.reference import read_index
from hcrmp_data.store import Store
from hcrmp_data.store.artifact import pruned_files

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "checkpoints"
REGENERATE = "make reference (paper-lite: python -m hcrmp_data.pipelines.reference --profile paper-lite --from-home H)"
INDEX = read_index(SHIPPED)


def _checkpoints(stages: dict[str, str]) -> dict[str, str]:
    return {s: a for s, a in stages.items() if s.startswith("train/")}


def _invoke(home: Path, *args: str) -> dict:
    result = CliRunner().invoke(cli, ["--home", str(home), *args, "--json"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def home(tmp_path_factory: pytest.TempPathFactory) -> Path:
    target = tmp_path_factory.mktemp("reference")
    merged = _invoke(target, "merge", "--allow-missing-inputs", str(SHIPPED))
    assert merged["copied"] and not merged["differs"]
    return target


def test_every_artifact_of_the_index_is_shipped_and_verifies(home: Path) -> None:
    assert "smoke" in INDEX
    store = Store(home)
    shipped = {i for stages in INDEX.values() for i in _checkpoints(stages).values()}
    assert shipped == {a.id for a in store.list("checkpoint")}
    assert all(store.exists(i) for stages in INDEX.values() for i in stages.values())
    report = _invoke(home, "verify", str(home), "--allow-missing-inputs")
    assert report["ok"], report["failures"]


def test_shipped_copies_leave_out_only_optimizer_state_and_eval_steps(home: Path) -> None:
    store = Store(home)
    for checkpoint in store.list("checkpoint"):
        assert list(pruned_files(checkpoint.path)) == ["policy/training.safetensors"], checkpoint.id
        assert (checkpoint.path / "policy" / "model.safetensors").is_file()
    for evaluation in store.list("eval"):
        assert list(pruned_files(evaluation.path)) == evaluation.manifest["tables"]["steps"]["files"]
        assert evaluation.table("episodes").num_rows > 0  # what the report reads is all there
    assert not [a.id for a in store.list() if a.kind not in ("checkpoint", "eval") and pruned_files(a.path)]


@pytest.mark.parametrize("profile_name", sorted(INDEX))
def test_shipped_checkpoints_are_the_current_profiles(home: Path, profile_name: str) -> None:
    from hcrmp_data.kb.build import kb_spec
    from hcrmp_data.kb.corpus import load_corpus
    from hcrmp_data.kb.embedders import make_embedder
    from hcrmp_data.rl.train_stage import train_spec

    profile, _ = load_profile(profile_name)
    checkpoints = _checkpoints(INDEX[profile_name])
    shipped_cells = {(t.scenario, t.density) for name, t, _ in profile.train_runs() if name in checkpoints}
    runs = {name: t for name, t, _ in profile.train_runs() if (t.scenario, t.density) in shipped_cells}
    assert set(checkpoints) == set(runs), f"profile changed: regenerate with {REGENERATE}"  # whole cells only
    if profile_name == "smoke":
        assert len(runs) == len(profile.train_runs())
    store = Store(home)
    embedder = make_embedder(profile.kb.embedder, profile.kb.embedder_options())
    kb_id = kb_spec(load_corpus(profile.kb.corpus), embedder, int(embedder.dim)).id
    assert kb_id in {a.id for a in store.list("kb")}, f"the KB changed: regenerate with {REGENERATE}"
    for stage, aid in checkpoints.items():
        hints = next((i for i in store.open(aid).inputs if i.startswith("hints-")), None)
        spec, *_ = train_spec(home, runs[stage], hints)
        assert spec.id == aid, f"{stage}: training now gives {spec.id}; regenerate with {REGENERATE}"


def test_a_shipped_checkpoint_evaluates_without_training(home: Path) -> None:
    hcrmp = INDEX["smoke"]["train/hcrmp/trilemma/medium/seed0"]
    doc = _invoke(home, "eval", "--checkpoint", hcrmp, "--episodes", "1")
    assert doc["metrics"][0]["method"] == "hcrmp" and doc["metrics"][0]["episodes"] == 1


@pytest.mark.parametrize("profile_name", sorted(INDEX))
def test_repro_from_the_shipped_checkpoints_trains_nothing(home: Path, profile_name: str) -> None:
    """A user's ``repro`` in a home merged from ``checkpoints/`` rebuilds the rollouts and finds the rest."""
    doc = _invoke(home, "repro", "--profile", profile_name, "--jobs", "2")
    assert doc["artifact"] == INDEX[profile_name]["report"]
    assert {s: doc["artifacts"][s] for s in INDEX[profile_name]} == INDEX[profile_name]
    shipped = {i for stages in INDEX.values() for i in _checkpoints(stages).values()}
    store = Store(home)
    assert {a.id for a in store.list("checkpoint")} == shipped  # no training ran
    assert all(list(pruned_files(c.path)) == ["policy/training.safetensors"] for c in store.list("checkpoint"))


@pytest.mark.parametrize("profile_name", sorted(INDEX))
def test_each_profiles_lock_pins_the_run_that_shipped_it(profile_name: str) -> None:
    lock = json.loads((ROOT / "pipelines" / f"{profile_name}.lock").read_text())
    stages = INDEX[profile_name]
    pinned = {aid for aid, entry in lock["artifacts"].items() if entry["kind"] in ("checkpoint", "eval", "report")}
    assert pinned == {a for s, a in stages.items() if s.startswith(("train/", "eval/", "report"))}, \
        f"regenerate both with {REGENERATE}"
    for aid in stages.values():
        manifest = json.loads((Store(SHIPPED).path_for(aid) / "manifest.json").read_text())
        assert manifest["content_hash"] == lock["artifacts"][aid]["content_hash"]
