"""``hcrmp-data bench learn`` end to end at a tiny budget: JSON shape, reference rows, output files.

One cell (merging/low), ppo and hcrmp for one PPO update of 2 envs x 64 steps, 2 evaluation episodes,
a hash-embedder KB and one scripted rollout episode for the hints: about 60 s on the shared 2-core machine.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli, main

TINY = ["--cells", "merging/low", "--steps", "128", "--episodes", "2", "--jobs", "2", "--kb-embedder", "hash",
        "--rollout-episodes", "1", "--hint-samples", "2",
        "--set", "ppo.n_envs=2", "--set", "ppo.n_steps=64", "--set", "ppo.minibatch_size=64",
        "--set", "ppo.n_epochs=2", "--set", "ppo.network.gru_size=16", "--set", "ppo.network.frames=2"]
ROW_KEYS = {"method", "kind", "scenario", "density", "seeds", "episodes", "SR", "CR", "SR_lo", "SR_hi", "env_steps",
            "wall_s"}


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    home = tmp_path_factory.mktemp("bench-home")
    out = tmp_path_factory.mktemp("bench-out")
    had_libsumo = "libsumo" in sys.modules
    result = CliRunner().invoke(cli, ["--home", str(home), "bench", "learn", *TINY, "--out", str(out), "--json"])
    assert result.exit_code == 0, (result.output, result.exception)
    if not had_libsumo:  # every simulation ran in a spawned worker
        assert "libsumo" not in sys.modules
    return {"home": home, "out": out, "doc": json.loads(result.stdout)}


def test_json_document_rows_and_reference_rows(bench: dict[str, Any]) -> None:
    from hcrmp_data.rl.eval_stage import eval_seeds
    from hcrmp_data.store import Store

    doc = bench["doc"]
    assert {"rows", "floors", "wall_s", "config"} <= set(doc) and doc["wall_s"] > 0
    rows = doc["rows"]
    assert [r["method"] for r in rows] == ["ppo", "hcrmp", "scripted", "zero", "brake"]
    for r in rows:
        assert ROW_KEYS <= set(r), r
        assert (r["scenario"], r["density"], r["episodes"]) == ("merging", "low", 2)
        assert 0.0 <= r["SR"] <= 100.0 and 0.0 <= r["CR"] <= 100.0 and r["SR"] + r["CR"] <= 100.0
    learned, references = rows[:2], rows[2:]
    store = Store(bench["home"])
    for r in learned:
        assert r["kind"] == "learned" and r["seeds"] == [0] and r["env_steps"] == 128 and r["wall_s"] > 0
        (ckpt,) = r["checkpoints"]
        assert store.open(ckpt).config["method"] == r["method"]
        scm = store.open(ckpt).config["scm"]  # None for ppo (it reads no hints): not in its id
        assert scm is None if r["method"] == "ppo" else scm["preseed"] is True
    assert learned[0]["eval"] == learned[1]["eval"]  # one eval artifact per cell, every checkpoint in it
    ev = store.open(learned[0]["eval"])
    seeds = sorted({(e["seed"], e["density"]) for e in ev.table("episodes").to_pylist()})
    assert seeds == sorted(eval_seeds("merging", "low", 2))  # the plans the reference tasks are built from
    for r in references:
        assert r["kind"] == "reference" and r["seeds"] == [] and r["env_steps"] == 0 and r["wall_s"] > 0
        assert r["eval_steps"] > 0
    hcrmp = store.open(learned[1]["checkpoints"][0])
    assert doc["inputs"]["hints"]["merging/low"] in hcrmp.inputs
    assert store.open(doc["inputs"]["hints"]["merging/low"]).inputs[0] == doc["inputs"]["rollouts"]["merging/low"]
    assert doc["config"]["cells"] == ["merging/low"] and doc["config"]["ppo"]["n_envs"] == 2


def test_floors_for_the_cell_present(bench: dict[str, Any]) -> None:
    floors = bench["doc"]["floors"]
    assert {(f["floor"], f["method"]) for f in floors} == {("ppo-sr", "ppo"), ("beats-trivial", "ppo"),
                                                          ("beats-trivial", "hcrmp")}
    rows = {r["method"]: r for r in bench["doc"]["rows"]}
    for f in floors:
        assert isinstance(f["pass"], bool) and f["value"] == rows[f["method"]][f["metric"]]
        if f["floor"] == "beats-trivial":
            assert f["threshold"] == max(rows["zero"]["SR"], rows["brake"]["SR"]) + 20


def test_output_files(bench: dict[str, Any]) -> None:
    out: Path = bench["out"]
    assert json.loads((out / "learn.json").read_text()) == bench["doc"]
    assert bench["doc"]["files"]["learn.png"] == str(out / "learn.png")
    assert (out / "learn.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    text = (out / "learn.md").read_text()
    assert text.startswith("# Learning benchmark") and "| merging | low | brake |" in text and "## Floors" in text


def test_hint_rounds_retrain_hcrmp_on_hints_topped_up_with_its_misses(bench: dict[str, Any]) -> None:
    from hcrmp_data.store import Store

    home = bench["home"]
    result = CliRunner().invoke(cli, ["--home", str(home), "bench", "learn", *TINY, "--hint-rounds", "2",
                                      "--out", str(home / "rounds"), "--json"])
    assert result.exit_code == 0, (result.output, result.exception)
    doc = json.loads(result.stdout)
    assert doc["config"]["hint_rounds"] == 2
    first = {r["method"]: r for r in bench["doc"]["rows"]}
    rows = {r["method"]: r for r in doc["rows"]}
    ppo, hcrmp = rows["ppo"], rows["hcrmp"]
    assert ppo["hint_rounds"] == 1 and ppo["checkpoints"] == first["ppo"]["checkpoints"]  # ppo reads no hints
    assert ppo["earlier_rounds"] == [[]] and ppo["env_steps_all_rounds"] == ppo["env_steps"] == 128
    assert hcrmp["hint_rounds"] == 2 and hcrmp["env_steps"] == 128 and hcrmp["env_steps_all_rounds"] == 256
    (round1,), = hcrmp["earlier_rounds"]
    assert round1 == first["hcrmp"]["checkpoints"][0]  # round 1 is the one-round run, found again
    store = Store(home)
    base = doc["inputs"]["hints"]["merging/low"]
    (topped,) = hcrmp["hints"]
    hints = store.open(topped)
    assert hints.inputs[:2] == (base, round1) and hints.summary["topped_up_from"] == base
    missed = store.open(round1).table("misses", columns=["prompt_hash"]).column(0).to_pylist()
    covered = set(hints.table("hints", columns=["prompt_hash"]).column(0).to_pylist())
    assert missed and set(missed) <= covered  # round 2 has a hint for every condition round 1 missed
    (final,) = hcrmp["checkpoints"]
    assert final != round1 and topped in store.open(final).inputs
    assert hcrmp["wall_s"] > store.open(final).summary["wall_s"]  # both rounds' cost
    assert hcrmp["eval"] != first["hcrmp"]["eval"] and final in store.open(hcrmp["eval"]).inputs
    assert "trained 2 rounds per seed" in (home / "rounds" / "learn.md").read_text()


def test_bad_options_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for args, expected in ((["--set", "steps=5"], "--steps"), (["--cells", "merging"], "SCENARIO/DENSITY"),
                           (["--methods", "dqn"], "unknown method"), (["--set", "ppo.n_stepz=3"], "n_stepz")):
        capsys.readouterr()
        with pytest.raises(SystemExit) as exc:
            main(["--home", str(tmp_path), "bench", "learn", *args, "--json"])
        assert exc.value.code == 1
        err = capsys.readouterr().err
        assert err.startswith("error: ") and expected in err and err.count("\n") == 1, err
