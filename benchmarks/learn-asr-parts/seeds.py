"""Seed by seed: evaluation SR / CR / timeouts and training outcomes of `bench learn` outputs.

    python benchmarks/learn-asr-parts/seeds.py LABEL=DIR/learn.json [LABEL=...] --home H [--out DIR]

For every learning row of each output and every training seed: the evaluation's success, collision
and timeout shares over its paired episodes, the distance it drove, and the shares of training
episodes that succeeded or timed out over the last 20 updates (episode-weighted). Reads the eval's
`episodes` and the checkpoint's `curve` tables from the home with DuckDB.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import duckdb

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "learn-asr-held"))
from compare import training_shares  # noqa: E402  (the sibling probe's reader of a checkpoint's curve)


def _eval(home: Path, eval_id: str, checkpoint: str) -> dict[str, float]:
    table = home / "artifacts" / "eval" / eval_id / "episodes.parquet"
    sr, cr, timeout, distance = duckdb.sql(
        f"select 100 * avg(SR), 100 * avg(CR), 100 * avg((outcome = 'timeout')::int), avg(TD) from '{table}' "
        f"where checkpoint = '{checkpoint}'").fetchall()[0]
    return {"SR": sr, "CR": cr, "timeout_pct": timeout, "distance_m": distance}


def _train(home: Path, checkpoint: str) -> dict[str, float | None]:
    shares = training_shares(home, checkpoint)
    return {k: shares[k] for k in ("train_success_pct", "train_timeout_pct")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="LABEL=path/to/learn.json")
    parser.add_argument("--home", type=Path, required=True)
    parser.add_argument("--out", type=Path, help="write seeds.json and seeds.md here")
    args = parser.parse_args()
    rows = []
    for item in args.runs:
        label, path = item.split("=", 1)
        doc = json.loads(Path(path).read_text())
        for r in doc["rows"]:
            if r["kind"] == "reference":
                continue
            for seed, checkpoint in zip(r["seeds"], r["checkpoints"], strict=True):
                rows.append({"run": label, "method": r["method"], "cell": f"{r['scenario']}/{r['density']}",
                             "seed": seed, "checkpoint": checkpoint,
                             **_eval(args.home, r["eval"], checkpoint), **_train(args.home, checkpoint)})
    lines = ["| run | method | cell | seed | SR | CR | timeouts | distance (m) | train success | train timeout |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['run']} | {r['method']} | {r['cell']} | {r['seed']} | {r['SR']:.0f} | {r['CR']:.0f} | "
              f"{r['timeout_pct']:.0f} | {r['distance_m']:.0f} | {r['train_success_pct']:.0f}% | "
              f"{r['train_timeout_pct']:.0f}% |" for r in rows]
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "seeds.json").write_text(json.dumps(rows, indent=1) + "\n")
        (args.out / "seeds.md").write_text(text + "\n")


if __name__ == "__main__":
    main()
