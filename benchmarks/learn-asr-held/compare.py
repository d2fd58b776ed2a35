"""Compare two `bench learn` outputs cell by cell: SR / CR, hint delivery and training outcomes.

    python benchmarks/learn-asr-held/compare.py BASE/learn.json NEW/learn.json --home H [--method hcrmp]

Per cell: evaluation SR / CR of both runs (seed 0's checkpoint), the share of the training's Semantic
Cache lookups answered by a hint of that very condition in time, the shares of training episodes that
succeeded or timed out over the last 20 updates, and whether the method beats the better trivial
policy by 20 points. Reads the checkpoints' `lookups` and `curve` tables from the home with DuckDB
("-" for a checkpoint the home does not hold).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import duckdb

from hcrmp_data.rl.bench import ALL_CELLS


def _rows(doc: dict, method: str) -> dict[tuple[str, str], dict]:
    return {(r["scenario"], r["density"]): r for r in doc["rows"] if r["method"] == method}


def training_shares(home: Path, checkpoint: str) -> dict[str, float | None]:
    """Delivered share of the training's lookups and its success / timeout shares over the last 20 updates."""
    root = home / "artifacts" / "checkpoint" / checkpoint
    if not root.is_dir():  # a run from another home: its evaluation is in learn.json, its training is not here
        return {"delivered_pct": None, "train_success_pct": None, "train_timeout_pct": None}
    lookups = root / "lookups.parquet"  # absent for a method without hints (ppo)
    delivered = (duckdb.sql(f"select avg((outcome = 'delivered')::int) from '{lookups}'").fetchall()[0][0]
                 if lookups.is_file() else None)
    last = duckdb.sql(f"select max(update) from '{root}/curve.parquet'").fetchall()[0][0]
    # episode-weighted: an update in which no episode ended has NaN shares
    success, timeout = duckdb.sql(f"select sum(share_success * episodes) / sum(episodes), "
                                  f"sum(share_timeout * episodes) / sum(episodes) from '{root}/curve.parquet' "
                                  f"where update > {last - 20} and episodes > 0").fetchall()[0]
    return {"delivered_pct": None if delivered is None else 100 * delivered,
            "train_success_pct": 100 * success, "train_timeout_pct": 100 * timeout}


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{value:.0f}%"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--home", type=Path, required=True)
    parser.add_argument("--method", default="hcrmp")
    parser.add_argument("--out", type=Path, help="write results.json and results.md here")
    args = parser.parse_args()
    base_doc, new_doc = json.loads(args.base.read_text()), json.loads(args.new.read_text())
    base, new = _rows(base_doc, args.method), _rows(new_doc, args.method)
    refs = {(r["scenario"], r["density"], r["method"]): r for r in new_doc["rows"] if r["kind"] == "reference"}
    out = []
    for cell in ALL_CELLS:
        if cell not in base or cell not in new:
            continue
        trivial = max(refs[(*cell, "zero")]["SR"], refs[(*cell, "brake")]["SR"])
        row = {"scenario": cell[0], "density": cell[1], "trivial_SR": trivial,
               "scripted": {k: refs[(*cell, "scripted")][k] for k in ("SR", "CR")}}
        for name, r in (("base", base[cell]), ("new", new[cell])):
            row[name] = {"SR": r["SR"], "CR": r["CR"], "checkpoint": r["checkpoints"][0], "eval": r["eval"],
                         **training_shares(args.home, r["checkpoints"][0])}
        out.append(row)
    head = ("| cell | base SR / CR | new SR / CR | delivered | train success | train timeout | beats trivial +20 |\n"
            "|---|---|---|---|---|---|---|")
    lines = [head]
    for r in out:
        b, n = r["base"], r["new"]
        beat = " -> ".join("yes" if x["SR"] >= r["trivial_SR"] + 20 else "no" for x in (b, n))
        shares = " | ".join(f"{_pct(b[k])} -> {_pct(n[k])}"
                            for k in ("delivered_pct", "train_success_pct", "train_timeout_pct"))
        lines.append(f"| {r['scenario']}/{r['density']} | {b['SR']:.0f} / {b['CR']:.0f} | "
                     f"{n['SR']:.0f} / {n['CR']:.0f} | {shares} | {beat} |")
    k = len(out)
    lines.append("")
    lines.append(f"Mean SR over {k} cells: base {sum(r['base']['SR'] for r in out) / k:.1f}, "
                 f"new {sum(r['new']['SR'] for r in out) / k:.1f}.")
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "results.json").write_text(json.dumps({"base": str(args.base), "new": str(args.new),
                                                           "rows": out}, indent=1) + "\n")
        (args.out / "results.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
