"""The paper's published numbers beside ours: Tables 1-3 and the numbers its text states.

Our method -> its ``paper_row`` (``rl.methods``; llm-reward's AutoReward iteration from its hints'
reflection round), our scenario/density -> the paper's condition/density names, looked up in the
paper's tables as transcribed in ``paper_results.toml`` (shipped with the package, never computed).
The Markdown of Tables 1-3 lives here too: every one of their cells is ours next to the paper's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from hcrmp_data.names import METRIC_NAMES, RATE_METRICS
from hcrmp_data.pipelines.report_tables import fmt, md_table, scm_markdown

if TYPE_CHECKING:
    from hcrmp_data.pipelines.config import Profile
    from hcrmp_data.store import Artifact

SAFETY_CRITICAL = ("trilemma", "occluded_pedestrian")  # the paper's Table 2 conditions
ABLATION = ("hcrmp", "hcrmp-no-asr", "hcrmp-no-csa", "hcrmp-no-scm")  # Table 3 rows (ours: + no-scm)
PAPER_FILE = "paper_results.toml"  # the paper's published tables, transcribed (package data of hcrmp_data.pipelines)
PAPER_TABLES = ("table1", "table2", "table3")
ITERATION_ROW = " (iter=0 / iter=K)"  # a paper_row whose iteration is the hints' reflection round (llm-reward)
NO_PAPER = "—"  # a cell the paper has no number for
CAVEAT = ("The paper's numbers come from CARLA (Town 2, camera images through ShuffleNetV2) with a live LLM's "
          "hints, at training budgets, episode counts and seeds it does not state; ours come from SUMO with a "
          "vector state and an offline, deterministic surrogate's hints at this profile's budgets. The values "
          "are therefore compared in kind (which method ranks above which, the direction of an ablation), not "
          "expected to match. The paper also counts every non-success as a collision (SR + CR = 100 in all "
          "but two of its cells), while our episodes can also end by timeout or off-road.")


def paper_bytes() -> bytes:
    """The shipped ``paper_results.toml`` (its sha256 is part of the report's config, so an edit changes the id)."""
    from importlib.resources import files

    return (files("hcrmp_data.pipelines") / PAPER_FILE).read_bytes()


def load_paper_results() -> dict[str, Any]:
    """The paper's published tables and stated numbers, as transcribed from its LaTeX source."""
    import tomllib

    return tomllib.loads(paper_bytes().decode("utf-8"))


def paper_row(method: str, rounds: Sequence[int] = (0,)) -> str:
    """The paper's row label for our ``method`` ("" when the paper has none).

    ``rl.methods`` names llm-reward's row "AutoReward (iter=0 / iter=K)"; the paper prints one row per
    iteration, so ``rounds`` (the reflection rounds of the evaluated checkpoints' hints) picks it.
    """
    from hcrmp_data.rl.methods import get_method

    row = get_method(method).paper_row
    if row.endswith(ITERATION_ROW):
        return row[: -len(ITERATION_ROW)] + f" (iter={'/'.join(str(r) for r in sorted(set(rounds)))})"
    return row


def paper_index(paper: dict[str, Any]) -> dict[tuple[str, str, str], dict[str, Any]]:
    """Every published cell, keyed by (row label, our scenario, our density); aliases resolved.

    Each value names its table (number, label) and the paper's condition and density as printed, so a
    reader can find it; Table 3 has no condition column, its cell is the one its text names.
    """
    conditions, densities, aliases = paper["conditions"], paper["densities"], paper.get("aliases", {})
    index: dict[tuple[str, str, str], dict[str, Any]] = {}

    def put(table: dict[str, Any], row: str, condition: str, density: str, values: dict[str, Any]) -> None:
        key = (aliases.get(row, row), conditions[condition], densities[density])
        assert key not in index, f"{PAPER_FILE}: {key} published twice"
        index[key] = {"row": key[0], "table": table["number"], "label": table["label"], "printed_row": row,
                      "condition": condition, "density": density,
                      "values": {m: float(values[m]) for m in table["metrics"]}}

    for name in PAPER_TABLES:
        table = paper[name]
        for row, cells in table["rows"].items():
            if "condition" in table:  # Table 3: one cell per row
                put(table, row, table["condition"], table["density"], cells)
                continue
            for condition, by_density in cells.items():
                for density, values in by_density.items():
                    put(table, row, condition, density, values)
    return index


def claim_cells(paper: dict[str, Any], claim: dict[str, Any]) -> list[tuple[str, str]]:
    """Our (scenario, density) of each cell a stated claim averages (none when it names no cells)."""
    return [(paper["conditions"][c], paper["densities"][d]) for c, d in claim["cells"]]


def table3_cell(paper: dict[str, Any]) -> tuple[str, str]:
    """Our (scenario, density) of Table 3, the ablation (its text names the cell; the table has no column)."""
    t3 = paper["table3"]
    return paper["conditions"][t3["condition"]], paper["densities"][t3["density"]]


def paper_cell(index: dict[tuple[str, str, str], dict[str, Any]], row: str, scenario: str,
               density: str) -> dict[str, Any]:
    """The paper's numbers for one of our (paper row, scenario, density), or ``{"row", "missing": why}``."""
    if not row:
        return {"row": "", "missing": "the paper has no row for this method"}
    cell = index.get((row, scenario, density))
    if cell is not None:
        return cell
    if not any(key[0] == row for key in index):
        return {"row": row, "missing": f"the paper has no {row} row"}
    return {"row": row, "missing": f"the paper has no {row} number for {scenario}, {density}"}


def reflection_rounds(store: Any, evals: Sequence[Artifact]) -> dict[tuple[str, str], tuple[int, ...]]:
    """(eval id, method) -> the reflection rounds of its checkpoints' hints, for methods with an iteration row."""
    from hcrmp_data.rl.methods import get_method

    out: dict[tuple[str, str], tuple[int, ...]] = {}
    for artifact in evals:
        pairs = artifact.table("episodes", columns=["method", "checkpoint"]).to_pylist()
        by_method: dict[str, set[int]] = {}
        for method, checkpoint in sorted({(p["method"], p["checkpoint"]) for p in pairs}):
            if not get_method(method).paper_row.endswith(ITERATION_ROW):
                continue
            hints = [i for i in store.open(checkpoint).inputs if i.startswith("hints-")]
            found = {int((store.open(h).config.get("reflection") or {}).get("round", 0)) for h in hints}
            by_method.setdefault(method, set()).update(found or {0})
        out.update({(artifact.id, m): tuple(sorted(r)) for m, r in by_method.items()})
    return out


def with_paper(rows: Sequence[dict[str, Any]], paper: dict[str, Any],
               rounds: dict[tuple[str, str], tuple[int, ...]] | None = None) -> list[dict[str, Any]]:
    """Eval metrics rows, each with ``paper``: the published cell of its method, condition and density."""
    index = paper_index(paper)
    rounds = rounds or {}
    return [{**r, "paper": paper_cell(index, paper_row(r["method"], rounds.get((r.get("artifact", ""), r["method"]),
                                                                                  (0,))),
                                      r["scenario"], r["density"])} for r in rows]


def claim_rows(paper: dict[str, Any], rows: Sequence[dict[str, Any]],
               surrogate_rate: float | None) -> list[dict[str, Any]]:
    """The paper's stated numbers, each with ours where we have its counterpart.

    A number that is a mean of table cells gets our mean over the same cells (rows from ``with_paper``)
    when every one was evaluated. The LLM's non-hallucination rate has no measured counterpart: the
    surrogate hallucinates at the rate its config sets (``surrogate_rate``; None for a real LLM, whose
    responses carry no flag), so that row gets the setting, marked as one (``setting``), never as ours.
    """
    out = []
    for claim in paper["claims"]:
        ours: float | None = None
        setting: float | None = None
        if claim["cells"]:
            cells = claim_cells(paper, claim)
            mine = {(r["scenario"], r["density"]): r for r in rows if r["paper"]["row"] == claim["row"]}
            found = [mine[c][claim["metric"]] for c in cells if c in mine]
            if len(found) == len(cells):
                ours = sum(found) / len(found)
                note = f"mean over the same {len(cells)} cells"
            else:
                note = f"{len(found)} of the {len(cells)} cells evaluated"
        elif claim["metric"] == "non-hallucination rate" and surrogate_rate is not None:
            setting = 100.0 * (1.0 - surrogate_rate)
            note = (f"a setting, not a measurement: the surrogate hallucinates at hints.surrogate.rate = "
                    f"{surrogate_rate:g}; what is measured (per scenario and kind, and anchoring) is under Hints")
        else:
            note = claim.get("note", "no counterpart")
        out.append({"text": claim["text"], "paper": float(claim["value"]), "unit": claim["unit"], "ours": ours,
                    "setting": setting, "note": note})
    return out


def _ci(row: dict[str, Any], m: str) -> str:
    return f"{fmt(row[m], 1)} [{fmt(row[m + '_lo'], 1)}, {fmt(row[m + '_hi'], 1)}]"


def _method_label(row: dict[str, Any]) -> str:
    paper = row.get("paper", {}).get("row") or row.get("paper_row")
    return f"{row['method']}" + (f" ({paper})" if paper else "")


def _paper_fmt(row: dict[str, Any], metrics: Sequence[str], sep: str = " / ") -> str:
    """The paper's numbers of ``row``'s cell as ``a / b (Tn)``, or the no-number mark; ``-`` for a metric the
    cell's table lacks (Table 1 has SR and CR only)."""
    cell = row.get("paper", {})
    if "values" not in cell:
        return NO_PAPER
    values = cell["values"]
    return sep.join(fmt(values.get(m), 1 if m in RATE_METRICS else 2) for m in metrics) + f" (T{cell['table']})"


def _paper_markdown(paper: dict[str, Any]) -> list[str]:
    return ["## The paper's numbers", "", CAVEAT, "",
           f"*paper* columns and rows: the number the paper publishes for the same method (its row in parentheses "
           f"after ours), condition and density, with the table it is from (T1: Table 1 `{paper['table1']['label']}`,"
           f" conventional conditions; T2: Table 2 `{paper['table2']['label']}`, safety-critical conditions; T3: "
           f"Table 3 `{paper['table3']['label']}`, the ablation, medium-density trilemma); {NO_PAPER} where the paper "
           f"has none. Transcribed from the paper's LaTeX source into `hcrmp_data/pipelines/{PAPER_FILE}` "
           "(`paper` in tables.json).", ""]


def _claims_markdown(claims: list[dict[str, Any]]) -> list[str]:
    out = ["## The paper's stated numbers", "", "Numbers the paper states in its text, and ours where we have the "
           "counterpart (same caveat as above).", ""]
    out += md_table(["the paper says", "paper", "ours", "how ours is computed"], [
        (c["text"], f"{c['paper']:g} {c['unit']}", _ours(c), c["note"]) for c in claims])
    return [*out, ""]


def _ours(claim: dict[str, Any]) -> str:
    """Our number of a claim row; a setting is marked as one, so it never reads as a measurement."""
    value = claim["ours"] if claim["ours"] is not None else claim.get("setting")
    if value is None:
        return NO_PAPER
    text = f"{fmt(value, 1 if claim['unit'] == '%' else 2)} {claim['unit']}"
    return text if claim["ours"] is not None else f"{text} (set, not measured)"


def _eval_markdown(rows: list[dict[str, Any]], scm: list[dict[str, Any]], profile: Profile,
                   paper: dict[str, Any] | None = None, claims: Sequence[dict[str, Any]] = ()) -> list[str]:
    out: list[str] = []
    cells = sorted({(r["scenario"], r["density"]) for r in rows})
    methods = sorted({r["method"] for r in rows})
    by = {(r["method"], r["scenario"], r["density"]): r for r in rows}
    level = f"{profile.eval.confidence * 100:.0f}%"
    names = ", ".join(f"`{a}`" for a in sorted({r["artifact"] for r in rows}))
    out += ["## Table 1: success and collision rates by method, condition and density", "",
            "SR / CR in % of evaluation episodes (fixed seeds, the same for every method), mean over training seeds "
            f"and episodes; eval artifacts: {names}. *paper*: the published SR / CR of the same row and cell.", ""]
    label = {r["method"]: _method_label(r) for r in rows}
    out += md_table(["method (paper row)", *(h for sc, d in cells for h in (f"{sc}, {d}: SR / CR", "paper"))], [
        (label[m],
         *(c for sc, d in cells for c in (
             (f"{fmt(by[(m, sc, d)]['SR'], 1)} / {fmt(by[(m, sc, d)]['CR'], 1)}", _paper_fmt(by[(m, sc, d)],
                                                                                                  RATE_METRICS))
             if (m, sc, d) in by else ("-", NO_PAPER)))) for m in methods])
    out += [""]
    critical = [c for c in cells if c[0] in SAFETY_CRITICAL]
    if critical:
        out += ["## Table 2: the seven metrics in the safety-critical conditions", "",
                f"Mean [{level} CI] (bootstrap over training seeds, then episodes). SR, CR in %; AS m/s, TD m, TS s, "
                "SV m/s, AV m/s^2. Under each of our rows, *paper*: the published numbers of its row in the same "
                "condition and density.", ""]
        for sc, d in critical:
            cell_rows = [by[(m, sc, d)] for m in methods if (m, sc, d) in by]
            out += [f"**{sc}, {d} density** (`{cell_rows[0]['artifact']}`; {cell_rows[0]['seeds']} seed(s) x "
                    f"{cell_rows[0]['episodes']} episodes)", ""]
            table_rows: list[tuple[Any, ...]] = []
            for r in cell_rows:
                table_rows.append((_method_label(r), *(_ci(r, m) for m in METRIC_NAMES)))
                cell = r.get("paper", {})
                if "values" in cell:
                    table_rows.append((f"↳ paper: {cell['row']} (T{cell['table']})",
                                       *(fmt(cell["values"][m], 1 if m in RATE_METRICS else 2) for m in METRIC_NAMES)))
                else:
                    table_rows.append((f"↳ paper: {NO_PAPER} ({cell.get('missing', 'not looked up')})",
                                       *(NO_PAPER for _ in METRIC_NAMES)))
            out += md_table(["method (paper row)", *METRIC_NAMES], table_rows)
            out += [""]
    else:
        out += ["## Table 2: not filled", "", f"No evaluated cell is safety-critical ({', '.join(SAFETY_CRITICAL)}).",
                ""]
    ablation = [m for m in ABLATION if m in methods]
    if len(ablation) > 1:
        out += ["## Table 3: ablation", "", "SR / CR in %, AS in m/s, per evaluated cell. *paper*: the published "
                "SR / CR / AS; the paper's ablation (T3) is in the medium-density trilemma only and has no "
                "full-HCRMP row (hcrmp's is Table 2's) and no SCM row.", ""]
        metrics3 = ("SR", "CR", "AS")
        table3 = [(label[m],
                   *(c for sc, d in cells for c in (
                       (f"{fmt(by[(m, sc, d)]['SR'], 1)} / {fmt(by[(m, sc, d)]['CR'], 1)} / "
                        f"{fmt(by[(m, sc, d)]['AS'], 2)}", _paper_fmt(by[(m, sc, d)], metrics3))
                       if (m, sc, d) in by else ("-", NO_PAPER))))
                  for m in ablation]
        if paper is not None:  # the paper's ablation rows no method of ours reproduces (its "HCRMP w/ ASR")
            ours = {paper_row(m) for m in ABLATION}
            where = table3_cell(paper)
            for row, values in paper["table3"]["rows"].items():
                if row not in ours and where in cells:
                    table3.append((f"{NO_PAPER} (paper only: {row})", *(c for cell in cells for c in (
                        ("-", " / ".join(fmt(float(values[m]), 1 if m != "AS" else 2) for m in metrics3) + " (T3)")
                        if cell == where else ("-", NO_PAPER)))))
        out += md_table(["method (paper row)", *(h for sc, d in cells for h in (f"{sc}, {d}: SR / CR / AS",
                                                                                "paper"))], table3)
        out += [""]
    else:
        out += ["## Table 3: not filled", "", f"The profile trains fewer than two of {', '.join(ABLATION)}.", ""]
    if claims:
        out += _claims_markdown(list(claims))
    if scm:
        out += scm_markdown(scm)
    return out
