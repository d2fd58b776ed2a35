"""The micro profile end to end: --json shape, report numbers from artifacts, rerun skips, kill resumes, verify."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from hcrmp_data.cli import cli
from hcrmp_data.pipelines import load_profile, plan
from hcrmp_data.store import Store, open_artifact

ROOT = Path(__file__).resolve().parents[2]
LOCK = ROOT / "pipelines" / "micro.lock"
REGENERATE = ("H=$(mktemp -d) && hcrmp-data --home $H repro --profile micro && "
              "hcrmp-data --home $H verify $H --write-lock pipelines/micro.lock")


@dataclass(frozen=True)
class Run:
    home: Path
    doc: dict[str, Any]
    stderr: str


def _repro(home: Path, profile: str = "micro") -> Run:
    """A run in its own process, as a user's is: what this test process imported (libsumo, from the sim
    tests) must not reach the manifests' policy checks."""
    result = subprocess.run([sys.executable, "-m", "hcrmp_data", "--home", str(home), "repro", "--profile", profile,
                             "--json"], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    return Run(home, json.loads(result.stdout), result.stderr)


@pytest.fixture(scope="module")
def micro(tmp_path_factory: pytest.TempPathFactory) -> Run:
    return _repro(tmp_path_factory.mktemp("micro-home"))


def test_json_shape_and_one_artifact_per_stage(micro: Run) -> None:
    doc = micro.doc
    assert set(doc) == {"artifact", "path", "report", "artifacts"}
    profile, _ = load_profile("micro")
    assert list(doc["artifacts"]) == [stage for stage, _ in plan(profile)]
    assert doc["artifact"] == doc["artifacts"]["report"]
    assert Path(doc["path"]) == Store(micro.home).path_for(doc["artifact"])
    assert Path(doc["report"]).is_file() and Path(doc["report"]).parent == Path(doc["path"])
    kinds = {stage: open_artifact(aid, micro.home).kind for stage, aid in doc["artifacts"].items()}
    expected = {"build-kb": "kb", "rollout/": "rollout", "gen-hints": "hints", "train/": "checkpoint",
                "top-up/": "hints", "eval/": "eval", "report": "report"}
    for stage, kind in kinds.items():
        assert kind == next(k for prefix, k in expected.items() if stage.startswith(prefix)), stage
    assert set(expected.values()) == set(kinds.values())  # every stage ran
    hcrmp = open_artifact(doc["artifacts"]["train/hcrmp/trilemma/medium/seed0"], micro.home)
    no_csa = open_artifact(doc["artifacts"]["train/hcrmp-no-csa/trilemma/medium/seed0"], micro.home)
    assert doc["artifacts"]["gen-hints"] in hcrmp.inputs and doc["artifacts"]["gen-hints/no-retrieval"] in no_csa.inputs
    report = open_artifact(doc["artifact"], micro.home)
    assert list(report.inputs) == [aid for stage, aid in doc["artifacts"].items() if stage != "report"]
    for stage, _ in plan(profile):
        assert f"] {stage} ..." in micro.stderr  # the per-stage progress display
    assert "built" in micro.stderr


def test_report_names_its_artifacts_and_takes_numbers_from_them(micro: Run) -> None:
    text = Path(micro.doc["report"]).read_text()
    for stage, aid in micro.doc["artifacts"].items():
        if stage != "report":
            assert f"`{aid}`" in text, stage
    report = open_artifact(micro.doc["artifact"], micro.home)
    tables = json.loads(report.file("tables.json").read_text())
    for row in tables["rollouts"]:
        episodes = open_artifact(row["artifact"], micro.home).table("episodes").to_pylist()
        assert row["episodes"] == len(episodes)
        assert row["SR"] == pytest.approx(100 * sum(e["SR"] for e in episodes) / len(episodes))
        assert row["AS"] == pytest.approx(sum(e["AS"] for e in episodes) / len(episodes))
        assert f"| {row['SR']:.1f} | {row['CR']:.1f} | {row['AS']:.2f} |" in text
    hints = open_artifact(micro.doc["artifacts"]["gen-hints"], micro.home).table("hints")
    assert tables["hints_overall"]["rows"] == hints.num_rows
    for row in tables["hints"]:
        conditions = open_artifact(row["artifact"], micro.home).table("conditions")
        assert row["hint_periods"] == conditions.num_rows
    (evaluation,) = [aid for stage, aid in micro.doc["artifacts"].items() if stage.startswith("eval/")]
    metrics = open_artifact(evaluation, micro.home).table("metrics").to_pylist()
    assert sorted(r["method"] for r in tables["eval"]) == sorted(r["method"] for r in metrics)
    for row in metrics:  # Table 1 and Table 2 cells are the eval artifact's metrics rows
        assert f"| {row['SR']:.1f} / {row['CR']:.1f} |" in text
        assert f"| {row['AS']:.1f} [{row['AS_lo']:.1f}, {row['AS_hi']:.1f}] |" in text
    for title in ("## Verdicts on the paper's claims", "## Table 1", "## Table 2", "## Table 3",
                  "## Semantic Cache outcomes", "### Hallucinations, measured"):
        assert title in text
    verdicts = {r["comparison"]: r for r in tables["verdicts"]}  # one training seed: nothing can be judged
    assert verdicts["SR hcrmp - ppo, trilemma/medium"]["why"] == "1 training seed(s) in common, 2 needed"
    assert verdicts["SR hcrmp - hcrmp-no-csa, trilemma/medium"]["kind"] == "ablation"
    assert {r["verdict"] for r in tables["verdicts"]} == {"inconclusive"}
    audit = tables["hints_overall"]["audit"]["by_scenario"]
    assert next(r for r in audit if r["scenario"] == "all")["responses"] == hints.num_rows
    figures = [f["path"] for f in report.manifest["files"] if f["path"].startswith("figures/")]
    assert {"figures/learning_curves.png", "figures/eval_returns.png", "figures/hint_weights.png"} <= set(figures)
    assert all(f"]({f})" in text for f in figures)


def test_rerun_skips_every_finished_stage(micro: Run) -> None:
    before = [a.id for a in Store(micro.home).list()]
    again = _repro(micro.home)
    assert again.doc == micro.doc
    assert [a.id for a in Store(micro.home).list()] == before
    assert again.stderr.count("exists, skipped") == len(micro.doc["artifacts"])
    assert "built" not in again.stderr


def test_verify_passes_after_repro(micro: Run) -> None:
    result = CliRunner().invoke(cli, ["--home", str(micro.home), "verify", str(micro.home), "--json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["ok"] is True and doc["checked"] == len(micro.doc["artifacts"])
    assert all(a["ok"] and not a["warnings"] for a in doc["artifacts"]), [a for a in doc["artifacts"] if a["warnings"]]


TINY = """
[pipeline]
name = "tiny"
stages = ["build-kb", "rollout", "report"]
[kb]
corpus = "CORPUS"
embedder = "hash"
[rollout]
scenarios = ["overtaking", "merging"]
densities = ["low"]
episodes = 2
[report]
renders = 0
"""


def test_micro_reproduces_its_lock(micro: Run) -> None:
    """pipelines/micro.lock pins every micro artifact's id and hashes: a fresh run must give the same bytes
    (platform-class artifacts built on another platform key are accepted as platform-differs)."""
    result = CliRunner().invoke(cli, ["--home", str(micro.home), "verify", str(micro.home), "--lock", str(LOCK),
                                      "--json"])
    doc = json.loads(result.stdout)
    lock = doc.get("lock", {})
    assert result.exit_code == 0 and doc["ok"], (
        f"micro no longer reproduces {LOCK.name}: {doc['failures'][:3]}; if a stage changed its output on purpose, "
        f"regenerate the lock: {REGENERATE}")
    assert not lock["missing"] and not lock["unlocked"] and not lock["mismatch"] and not lock["metric_mismatch"]
    assert len(lock["match"]["exact"]) + len(lock["match"]["platform"]) + len(lock["platform_differs"]) + len(
        lock["metric_match"]) == len(set(micro.doc["artifacts"].values()))


def test_killed_run_resumes_to_the_same_artifacts(tmp_path: Path) -> None:
    """SIGKILL a repro once its first stage is done; the rerun skips that stage and ends where an unkilled run did."""
    profile = tmp_path / "tiny.toml"
    profile.write_text(TINY.replace("CORPUS", str(ROOT / "kb")))
    home = tmp_path / "killed"
    env = {**os.environ, "HCRMP_HOME": str(home)}
    proc = subprocess.Popen([sys.executable, "-c", "from hcrmp_data.cli import main; main()", "repro", "--profile",
                             str(profile)], cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not list((home / "artifacts" / "kb").glob("*/manifest.json")):
            assert proc.poll() is None, "repro ended before it could be killed"
            assert time.monotonic() < deadline, "the kb stage did not finish in time"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the repro and the rollout workers it spawned
        proc.wait()
    assert not list((home / "artifacts").glob("report/*"))
    resumed = _repro(home, str(profile))
    assert "build-kb: exists, skipped" in resumed.stderr
    clean = _repro(tmp_path / "clean", str(profile))
    assert resumed.doc["artifacts"] == clean.doc["artifacts"]  # same configs and inputs, same ids
    for aid in resumed.doc["artifacts"].values():  # and, on this machine, the same content
        assert open_artifact(aid, home).manifest["content_hash"] == open_artifact(aid, clean.home).manifest[
            "content_hash"], aid


def test_query_sees_evaluation_episodes_by_method(micro: Run) -> None:
    from hcrmp_data.store.duckdb_views import run_query

    result = run_query("SELECT method, count(*) AS n FROM episodes WHERE method IS NOT NULL GROUP BY 1 ORDER BY 1",
                       micro.home)
    profile, _ = load_profile("micro")
    assert [row[0] for row in result.rows] == sorted(profile.train.methods)
    assert all(row[1] > 0 for row in result.rows)
