"""The paper's published numbers (pipelines/paper_results.toml) and how the report maps our rows onto them.

Fast and unit-level: the data file's structure, spot values checked by hand against the paper's LaTeX
source (HCRMP-paper.tex, outside this repository), its text's averages recomputed from the transcribed
tables, the row/condition/density mapping, and Tables 1-3 built from synthetic metrics rows.
"""

from __future__ import annotations

import fnmatch
import json
import math
import tomllib
from pathlib import Path
from typing import Any

import pytest

from hcrmp_data.config import finite_json
from hcrmp_data.names import METRIC_NAMES
from hcrmp_data.pipelines import load_profile
from hcrmp_data.pipelines import paper_results as rp
from hcrmp_data.rl.methods import METHODS
from hcrmp_data.sim.scenarios import DENSITIES, SCENARIOS

ROOT = Path(__file__).resolve().parents[2]
PAPER_ONLY = {"HCRMP w/ ASR"}  # the paper's rows no method of ours reproduces (docs/rl.md)


@pytest.fixture(scope="module")
def paper() -> dict[str, Any]:
    return rp.load_paper_results()


def _cells(paper: dict[str, Any], name: str) -> list[tuple[str, str, str, dict[str, Any]]]:
    """(row, condition, density, values) of one table, as printed."""
    table = paper[name]
    if "condition" in table:
        return [(row, table["condition"], table["density"], v) for row, v in table["rows"].items()]
    return [(row, c, d, v) for row, by_c in table["rows"].items() for c, by_d in by_c.items() for d, v in by_d.items()]


def test_structure_names_are_ours_or_mapped(paper: dict[str, Any]) -> None:
    assert paper["format_version"] == 1
    assert set(paper["conditions"].values()) == set(SCENARIOS)
    assert set(paper["densities"].values()) == set(DENSITIES)
    assert set(paper["units"]) == set(METRIC_NAMES)
    sizes = {"table1": (6, 2, 3), "table2": (4, 2, 3), "table3": (3, 1, 1)}  # rows x conditions x densities
    for number, name in enumerate(rp.PAPER_TABLES, start=1):
        table = paper[name]
        assert table["number"] == number and table["label"].startswith("tab:") and table["caption"]
        assert set(table["metrics"]) <= set(METRIC_NAMES)
        cells = _cells(paper, name)
        rows, conds, dens = sizes[name]
        assert len(cells) == rows * conds * dens, name
        for row, condition, density, values in cells:
            assert condition in paper["conditions"] and density in paper["densities"], (name, row)
            assert list(values) == table["metrics"], (name, row, condition, density)
            assert all(isinstance(v, int | float) and math.isfinite(v) for v in values.values())
    assert set(paper["table1"]["category"]) == set(paper["table1"]["rows"])
    for alias, row in paper["aliases"].items():
        assert alias != row and row in paper["table1"]["rows"]


def test_every_paper_row_of_methods_is_in_the_data(paper: dict[str, Any]) -> None:
    rows = {key[0] for key in rp.paper_index(paper)}
    ours = set()
    for name, method in METHODS.items():
        if not method.paper_row:
            assert rp.paper_row(name) == ""
            continue
        resolved = {rp.paper_row(name, (k,)) for k in (0, 5)}  # llm-reward: the paper's iter=0 and iter=5 rows
        assert resolved <= rows, (name, resolved - rows)
        ours |= resolved
    assert rows - ours == PAPER_ONLY


def test_spot_values_checked_by_hand_against_the_tex(paper: dict[str, Any]) -> None:
    t1, t2, t3 = (paper[n] for n in rp.PAPER_TABLES)
    assert (t1["label"], t1["caption"]) == ("tab:main_results", "Performance Comparison in Conventional "
                                            "Conditions under Different Traffic Densities")
    assert (t2["label"], t3["label"]) == ("tab:critical_results_updated", "tab:ablation_results")
    assert t1["rows"]["Vanilla PPO"]["Overtaking"]["Low Density"] == {"SR": 80.0, "CR": 20.0}
    assert t1["rows"]["VLM-RL"]["Overtaking"]["Low Density"] == {"SR": 54.0, "CR": 45.0}
    assert t1["rows"]["AutoReward (iter=5)"]["Merging"]["Low Density"] == {"SR": 94.0, "CR": 6.0}
    assert t1["rows"]["HCRMP"]["Merging"]["High Density"] == {"SR": 86.0, "CR": 14.0}
    assert t2["rows"]["E2ECLA"]["Occluded Pedestrian"]["Medium"] == {
        "SR": 37.0, "CR": 63.0, "AS": 7.19, "TD": 31.53, "TS": 39.72, "SV": 3.02, "AV": 2.62}
    assert t2["rows"]["Autoreward(iter=5)"]["Trilemma"]["Low"]["TS"] == 34.3
    assert t2["rows"]["VLM-RL"]["Trilemma"]["Low"]["TD"] == 283.13
    assert t2["rows"]["HCRMP"]["Trilemma"]["Low"] == {
        "SR": 75.0, "CR": 28.0, "AS": 10.24, "TD": 88.20, "TS": 51.58, "SV": 9.57, "AV": 1.44}
    assert t2["rows"]["HCRMP"]["Trilemma"]["Medium"]["AV"] == 1.23
    assert (t3["condition"], t3["density"]) == ("Trilemma", "Medium")
    assert t3["rows"]["HCRMP w/o ASR"] == {"SR": 40, "CR": 60, "AS": 7.52, "TD": 44.34, "TS": 47.74, "SV": 6.94,
                                           "AV": 2.95}
    assert t3["rows"]["HCRMP w/o CSA"]["TS"] == 54.44 and t3["rows"]["HCRMP w/ ASR"]["AV"] == 2.26


def test_sr_plus_cr_exceptions_are_exactly_the_listed_cells(paper: dict[str, Any]) -> None:
    found = {(paper[name]["number"], row, c, d, v["SR"] + v["CR"])
             for name in rp.PAPER_TABLES for row, c, d, v in _cells(paper, name) if v["SR"] + v["CR"] != 100}
    listed = {(e["table"], e["row"], e["condition"], e["density"], e["sum"]) for e in paper["sr_cr_not_100"]}
    assert found == listed


def test_the_texts_averages_are_means_of_the_transcribed_cells(paper: dict[str, Any]) -> None:
    """A cross-check of the transcription: the text's averages come out of the tables as typed in."""
    index = rp.paper_index(paper)
    checked = 0
    for claim in paper["claims"]:
        if not claim["cells"]:
            continue
        values = [index[(claim["row"], paper["conditions"][c], paper["densities"][d])] for c, d in claim["cells"]]
        assert {v["table"] for v in values} <= set(claim["tables"])
        mean = sum(v["values"][claim["metric"]] for v in values) / len(values)
        decimals = len(str(claim["value"]).split(".")[1])
        assert abs(mean - claim["value"]) <= 0.5 * 10 ** -decimals + 1e-9, claim["text"]
        checked += 1
    assert checked == 6


def test_paper_row_resolves_the_autoreward_iteration() -> None:
    assert rp.paper_row("hcrmp") == "HCRMP" and rp.paper_row("curriculum-ppo") == "E2ECLA"
    assert rp.paper_row("llm-reward") == "AutoReward (iter=0)"
    assert rp.paper_row("llm-reward", (5,)) == "AutoReward (iter=5)"
    assert rp.paper_row("llm-reward", (5, 0, 5)) == "AutoReward (iter=0/5)"  # mixed rounds: no single row
    assert rp.paper_row("mc-ppo") == rp.paper_row("hcrmp-no-scm") == ""


def test_paper_cell_maps_our_names_and_says_why_when_missing(paper: dict[str, Any]) -> None:
    index = rp.paper_index(paper)
    cell = rp.paper_cell(index, "HCRMP", "trilemma", "medium")
    assert (cell["table"], cell["label"], cell["condition"], cell["density"]) == (
        2, "tab:critical_results_updated", "Trilemma", "Medium")
    assert cell["values"]["SR"] == 69.0 and cell["values"]["TD"] == 79.91
    assert rp.paper_cell(index, "HCRMP", "overtaking", "high")["values"] == {"SR": 87.0, "CR": 13.0}
    no_csa = rp.paper_cell(index, "HCRMP w/o CSA", "trilemma", "medium")
    assert no_csa["table"] == 3 and no_csa["values"]["SR"] == 48.0
    auto = rp.paper_cell(index, "AutoReward (iter=5)", "occluded_pedestrian", "high")
    assert auto["printed_row"] == "Autoreward(iter=5)" and auto["values"]["CR"] == 76.0
    assert "no row" in rp.paper_cell(index, "", "trilemma", "medium")["missing"]
    assert rp.paper_cell(index, "AutoReward (iter=3)", "merging", "low")["missing"] == (
        "the paper has no AutoReward (iter=3) row")
    for row, scenario, density in (("Vanilla PPO", "trilemma", "medium"), ("AutoReward (iter=0)", "trilemma", "low"),
                                   ("HCRMP w/o ASR", "trilemma", "low"), ("HCRMP", "trilemma", "mixed")):
        assert rp.paper_cell(index, row, scenario, density)["missing"] == (
            f"the paper has no {row} number for {scenario}, {density}")


def _row(method: str, scenario: str, density: str, sr: float, cr: float, artifact: str = "eval-0") -> dict[str, Any]:
    """A synthetic eval metrics row (the shape of rl.stats.metrics_rows plus the artifact id)."""
    row: dict[str, Any] = {"method": method, "paper_row": METHODS[method].paper_row, "scenario": scenario,
                           "density": density, "seeds": 1, "episodes": 4, "ci": "episodes", "artifact": artifact}
    for m, v in zip(METRIC_NAMES, (sr, cr, 9.5, 80.0, 40.0, 2.5, 1.5), strict=True):
        row.update({m: v, f"{m}_lo": v - 1.0, f"{m}_hi": v + 1.0})
    return row


SYNTHETIC = [
    _row("hcrmp", "trilemma", "medium", 50.0, 25.0), _row("hcrmp-no-csa", "trilemma", "medium", 40.0, 30.0),
    _row("hcrmp-no-asr", "trilemma", "medium", 35.0, 40.0), _row("mc-ppo", "trilemma", "medium", 20.0, 60.0),
    _row("llm-reward", "trilemma", "medium", 30.0, 45.0), _row("ppo", "overtaking", "low", 75.0, 25.0, "eval-1"),
    _row("hcrmp", "occluded_pedestrian", "high", 60.0, 30.0, "eval-2"),
    _row("hcrmp", "trilemma", "high", 70.0, 20.0, "eval-3"),
]


def test_tables_put_the_papers_number_next_to_ours(paper: dict[str, Any]) -> None:
    rows = rp.with_paper(SYNTHETIC, paper, {("eval-0", "llm-reward"): (5,)})
    assert [r["paper"].get("table") for r in rows] == [2, 3, 3, None, 2, 1, 2, 2]
    assert rows[4]["paper"]["row"] == "AutoReward (iter=5)" and rows[4]["paper"]["values"]["SR"] == 58.0
    json.dumps(finite_json(rows), allow_nan=False)  # tables.json carries both
    profile, _ = load_profile("micro")
    text = "\n".join(rp._eval_markdown(rows, [], profile, paper))
    # Table 1: our SR / CR cell (unchanged) and the paper's next to it
    # (columns: occluded_pedestrian/high, overtaking/low, trilemma/high, trilemma/medium, each ours + paper)
    assert "| hcrmp (HCRMP) | 60.0 / 30.0 | 61.0 / 39.0 (T2) | - | — | 70.0 / 20.0 | 64.0 / 36.0 (T2) | " \
           "50.0 / 25.0 | 69.0 / 31.0 (T2) |" in text
    assert "| ppo (Vanilla PPO) | - | — | 75.0 / 25.0 | 80.0 / 20.0 (T1) | - | — | - | — |" in text
    assert "| mc-ppo | - | — | - | — | - | — | 20.0 / 60.0 | — |" in text
    assert "| llm-reward (AutoReward (iter=5)) |" in text
    # Table 2: a paper row under each of ours, or a dash row saying why
    assert "| ↳ paper: HCRMP (T2) | 69.0 | 31.0 | 10.08 | 79.91 | 49.72 | 10.14 | 1.23 |" in text
    assert "| ↳ paper: HCRMP w/o ASR (T3) | 40.0 | 60.0 | 7.52 | 44.34 | 47.74 | 6.94 | 2.95 |" in text
    assert "| ↳ paper: — (the paper has no row for this method) | — | — | — | — | — | — | — |" in text
    # Table 3: the ablation with the paper's SR / CR / AS, and the paper's row we have no method for
    table3 = text[text.index("## Table 3"):]
    assert "| hcrmp-no-csa (HCRMP w/o CSA) | - | — | - | — | - | — | 40.0 / 30.0 / 9.50 | 48.0 / 52.0 / 6.01 (T3) |" \
        in table3
    assert "| — (paper only: HCRMP w/ ASR) | - | — | - | — | - | — | - | 54.0 / 46.0 / 7.27 (T3) |" in table3


def test_claims_get_our_mean_over_the_same_cells(paper: dict[str, Any]) -> None:
    rows = rp.with_paper(SYNTHETIC, paper)
    claims = {c["text"]: c for c in rp.claim_rows(paper, rows, 0.25)}
    by_text = {c["text"]: c for c in paper["claims"]}
    high_sr = next(t for t in by_text if "a SR of 62.5%" in t)
    assert claims[high_sr]["paper"] == 62.5 and claims[high_sr]["ours"] == pytest.approx(65.0)  # (60 + 70) / 2
    assert claims[high_sr]["note"] == "mean over the same 2 cells"
    overall = next(t for t in by_text if "80.3%" in t)
    assert claims[overall]["ours"] is None and claims[overall]["note"] == "3 of the 12 cells evaluated"
    llm = next(t for t in by_text if "57.95%" in t)  # the surrogate's rate is set: never shown as ours
    assert claims[llm]["ours"] is None and claims[llm]["setting"] == pytest.approx(75.0)
    real_llm = {c["text"]: c for c in rp.claim_rows(paper, rows, None)}[llm]
    assert real_llm["ours"] is None and real_llm["setting"] is None
    text = "\n".join(rp._claims_markdown(list(claims.values())))
    assert "| 62.5 % | 65.0 % | mean over the same 2 cells |" in text
    assert "| 57.95 % | 75.0 % (set, not measured) | a setting, not a measurement:" in text


def test_caveat_and_sources_are_in_the_report_text(paper: dict[str, Any]) -> None:
    text = "\n".join(rp._paper_markdown(paper))
    assert "CARLA" in text and "live LLM" in text and "compared in kind" in text
    for name in rp.PAPER_TABLES:
        assert f"`{paper[name]['label']}`" in text


def test_the_data_file_ships_with_the_package() -> None:
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    patterns = pyproject["tool"]["setuptools"]["package-data"]["hcrmp_data"]
    assert any(fnmatch.fnmatch(f"pipelines/{rp.PAPER_FILE}", p) for p in patterns)
    assert rp.paper_bytes() == (ROOT / "hcrmp_data" / "pipelines" / rp.PAPER_FILE).read_bytes()


def test_a_paper_cell_without_a_metric_shows_a_dash() -> None:
    """Table 3 asks for SR / CR / AS; hcrmp's paper cell outside Table 2 is Table 1's, which has no AS."""
    row = {"paper": {"table": 1, "values": {"SR": 80.0, "CR": 20.0}}}
    assert rp._paper_fmt(row, ("SR", "CR", "AS")) == "80.0 / 20.0 / - (T1)"
    assert rp._paper_fmt({}, ("SR",)) == rp.NO_PAPER
