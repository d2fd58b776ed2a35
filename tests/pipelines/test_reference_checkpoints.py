"""The shipped ``checkpoints/``: a partial store that merges, verifies, matches the current smoke profile's
training ids (so a change to training invalidates it loudly) and evaluates without training."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli
from hcrmp_data.pipelines import load_profile
from hcrmp_data.pipelines.reference import INDEX_FILE
from hcrmp_data.store import Store

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "checkpoints"
REGENERATE = "make reference"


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


def test_every_checkpoint_of_the_index_is_shipped_and_verifies(home: Path) -> None:
    index = json.loads((SHIPPED / INDEX_FILE).read_text())
    store = Store(home)
    assert set(index["checkpoints"].values()) == {a.id for a in store.list("checkpoint")}
    report = _invoke(home, "verify", str(home), "--allow-missing-inputs")
    assert report["ok"]


def test_shipped_checkpoints_are_the_current_smoke_profiles(home: Path) -> None:
    from hcrmp_data.rl.stage import train_spec

    index = json.loads((SHIPPED / INDEX_FILE).read_text())
    profile, _ = load_profile(index["profile"])
    runs = {name: train for name, train, _ in profile.train_runs()}
    assert set(index["checkpoints"]) == set(runs), f"profile changed: regenerate with {REGENERATE}"
    store = Store(home)
    from hcrmp_data.kb.build import kb_spec
    from hcrmp_data.kb.corpus import load_corpus
    from hcrmp_data.kb.embedders import make_embedder

    embedder = make_embedder(profile.kb.embedder, profile.kb.embedder_options())
    kb_id = kb_spec(load_corpus(profile.kb.corpus), embedder, int(embedder.dim)).id
    assert [a.id for a in store.list("kb")] == [kb_id], f"the KB changed: regenerate with {REGENERATE}"
    for stage, aid in index["checkpoints"].items():
        hints = next((i for i in store.open(aid).inputs if i.startswith("hints-")), None)
        spec, *_ = train_spec(home, runs[stage], hints)
        assert spec.id == aid, f"{stage}: training now gives {spec.id}; regenerate with {REGENERATE}"


def test_a_shipped_checkpoint_evaluates_without_training(home: Path) -> None:
    index = json.loads((SHIPPED / INDEX_FILE).read_text())
    hcrmp = index["checkpoints"]["train/hcrmp/trilemma/medium/seed0"]
    doc = _invoke(home, "eval", "--checkpoint", hcrmp, "--episodes", "1")
    assert doc["metrics"][0]["method"] == "hcrmp" and doc["metrics"][0]["episodes"] == 1


def test_smoke_lock_pins_the_run_that_shipped_them() -> None:
    lock = json.loads((ROOT / "pipelines" / "smoke.lock").read_text())
    index = json.loads((SHIPPED / INDEX_FILE).read_text())
    pinned = {aid for aid, entry in lock["artifacts"].items() if entry["kind"] == "checkpoint"}
    assert pinned == set(index["checkpoints"].values()), f"regenerate both with {REGENERATE}"
    for aid in pinned:
        manifest = json.loads((Store(SHIPPED).path_for(aid) / "manifest.json").read_text())
        assert manifest["content_hash"] == lock["artifacts"][aid]["content_hash"]
