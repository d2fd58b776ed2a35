"""``bench learn``'s verdicts and files: the floors, the Markdown table, the learning curves, the outputs.

The floors are the least a learned method must show before its numbers mean anything (docs/rl.md,
"Learning benchmark"); each is checked only for the cells and methods a run has:

    ppo-sr          ppo SR >= 60 % on overtaking/low and merging/low (the easy cells)
    beats-trivial   in every cell, each learned method's SR >= max(zero SR, brake SR) + 20 points
    hcrmp-safe      hcrmp CR < 50 % on trilemma, at every density
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hcrmp_data.config import finite_json

PPO_FLOOR_CELLS = (("overtaking", "low"), ("merging", "low"))
PPO_FLOOR_SR = 60.0  # %
TRIVIAL_MARGIN = 20.0  # SR points above the better of zero and brake
TRILEMMA_CR_CEILING = 50.0  # %
OUTPUT_FILES = ("learn.json", "learn.md", "learn.png")


def _floor(name: str, rule: str, row: dict[str, Any], metric: str, op: str, threshold: float,
           **extra: Any) -> dict[str, Any]:
    value = float(row[metric])
    ok = value >= threshold if op == ">=" else value < threshold
    return {"floor": name, "rule": rule, "scenario": row["scenario"], "density": row["density"],
            "method": row["method"], "metric": metric, "value": value, "op": op, "threshold": threshold,
            "pass": bool(ok and math.isfinite(value)), **extra}


def evaluate_floors(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each floor (module doc) the rows allow, with its numbers and ``pass``."""
    by = {(r["method"], r["scenario"], r["density"]): r for r in rows}
    cells = list(dict.fromkeys((r["scenario"], r["density"]) for r in rows))
    out = []
    for cell in PPO_FLOOR_CELLS:
        if ("ppo", *cell) in by:
            out.append(_floor("ppo-sr", f"ppo SR >= {PPO_FLOOR_SR:g} on overtaking/low and merging/low",
                              by[("ppo", *cell)], "SR", ">=", PPO_FLOOR_SR))
    for cell in cells:
        zero, brake = by.get(("zero", *cell)), by.get(("brake", *cell))
        if zero is None or brake is None:
            continue
        trivial = max(float(zero["SR"]), float(brake["SR"]))
        for r in rows:
            if r["kind"] == "learned" and (r["scenario"], r["density"]) == cell:
                out.append(_floor("beats-trivial", f"SR >= max(zero SR, brake SR) + {TRIVIAL_MARGIN:g}", r, "SR",
                                  ">=", trivial + TRIVIAL_MARGIN, zero_SR=float(zero["SR"]),
                                  brake_SR=float(brake["SR"])))
    for cell in cells:
        if cell[0] == "trilemma" and ("hcrmp", *cell) in by:
            out.append(_floor("hcrmp-safe", f"hcrmp CR < {TRILEMMA_CR_CEILING:g} on trilemma at every density",
                              by[("hcrmp", *cell)], "CR", "<", TRILEMMA_CR_CEILING))
    return out


def _pct(row: dict[str, Any], metric: str) -> str:
    lo, hi = row.get(f"{metric}_lo"), row.get(f"{metric}_hi")
    value = row[metric]
    if lo is None or hi is None:
        return f"{value:.1f}"
    return f"{value:.1f} [{lo:.1f}, {hi:.1f}]"


def markdown(document: dict[str, Any]) -> str:
    """The rows and floors as Markdown (what the text output prints and ``learn.md`` holds)."""
    config = document["config"]
    confidence = int(round(100 * config["eval"]["confidence"]))
    lines = ["# Learning benchmark (hcrmp-data bench learn)", "",
             f"{config['steps']} env steps per run (rounded up to whole rollouts), seeds {config['seeds']}, "
             f"{config['episodes']} paired evaluation episodes per checkpoint and per reference policy.", "",
             f"| scenario | density | method | seeds x episodes | SR % [{confidence}% CI] | CR % [{confidence}% CI] "
             "| env steps | wall s |",
             "|---|---|---|---|---|---|---|---|"]
    for r in document["rows"]:
        runs = f"{len(r['seeds'])} x {r['episodes']}" if r["kind"] == "learned" else f"- x {r['episodes']}"
        lines.append(f"| {r['scenario']} | {r['density']} | {r['method']} | {runs} | {_pct(r, 'SR')} | "
                     f"{_pct(r, 'CR')} | {r['env_steps']} | {r['wall_s']:.1f} |")
    lines += ["", "Learned rows: env steps and wall s are the training's, summed over seeds (wall s as measured "
              "when the checkpoint was built). Reference rows (scripted, zero = [0, 0], brake = [-1, 0]) train "
              "nothing: env steps 0, wall s their evaluation's. SR + CR need not be 100 (timeouts, off-road).", ""]
    if config.get("hint_rounds", 1) > 1:
        lines[-1:-1] = [f"Hint methods trained {config['hint_rounds']} rounds per seed, each from scratch on the "
                        "last round's hints topped up with its training misses; the last round is evaluated. Env "
                        "steps are that round's, wall s every round's."]
    floors = document["floors"]
    if floors:
        lines += ["## Floors", "", "| floor | cell | method | value | threshold | result |",
                  "|---|---|---|---|---|---|"]
        for f in floors:
            lines.append(f"| {f['rule']} | {f['scenario']}/{f['density']} | {f['method']} | {f['metric']} "
                         f"{f['value']:.1f} | {f['op']} {f['threshold']:.1f} | {'pass' if f['pass'] else 'FAIL'} |")
        failed = sum(not f["pass"] for f in floors)
        lines += ["", f"{len(floors) - failed} of {len(floors)} floors pass."]
    else:
        lines += ["No floor applies to these cells and methods."]
    lines.append(f"Total wall time {document['wall_s']:.1f} s.")
    return "\n".join(lines) + "\n"


def curves_png(curves: dict[tuple[str, str], list[tuple[str, int, list[dict[str, Any]]]]], dpi: int = 80) -> bytes:
    """Training success share (solid, left axis) and mean return (dashed, right axis) against env steps:
    one subplot per cell, one line per method and seed (Agg backend, no metadata)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = list(curves)
    ncols = min(3, max(1, len(cells)))
    nrows = max(1, math.ceil(len(cells) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.2 * nrows), squeeze=False)
    methods = sorted({m for runs in curves.values() for m, _, _ in runs})
    colours = {m: plt.get_cmap("tab10")(i % 10) for i, m in enumerate(methods)}
    for k, ax in enumerate(axes.flat):
        if k >= len(cells):
            ax.axis("off")
            continue
        scenario, density = cells[k]
        returns = ax.twinx()
        for method, seed, rows in curves[cells[k]]:
            steps = [r["env_steps"] for r in rows]
            success = [_nan(r.get("share_success")) for r in rows]
            label = f"{method} seed {seed}"
            ax.plot(steps, success, color=colours[method], marker=".", alpha=0.9, label=label)
            returns.plot(steps, [_nan(r.get("mean_return")) for r in rows], color=colours[method], linestyle="--",
                         marker="x", alpha=0.6)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"{scenario}/{density}", fontsize=9)
        ax.set_xlabel("env steps", fontsize=8)
        ax.set_ylabel("training success share (solid)", fontsize=8)
        returns.set_ylabel("mean return (dashed)", fontsize=8)
        ax.tick_params(labelsize=7)
        returns.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _nan(value: Any) -> float:
    return math.nan if value is None else float(value)


def write_outputs(out_dir: str | Path, document: dict[str, Any],
                  curves: dict[tuple[str, str], list[tuple[str, int, list[dict[str, Any]]]]]) -> dict[str, str]:
    """``learn.json``, ``learn.md`` and ``learn.png`` in ``out_dir`` (replaced each run); their paths.

    The paths go into ``document["files"]`` first, so ``learn.json`` and ``--json`` print the same document.
    """
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: out / name for name in OUTPUT_FILES}
    document["files"] = {name: str(p) for name, p in paths.items()}
    for name, data in (("learn.json", (json.dumps(finite_json(document), indent=2) + "\n").encode()),
                       ("learn.md", markdown(document).encode()), ("learn.png", curves_png(curves))):
        tmp = paths[name].with_suffix(paths[name].suffix + ".partial")
        tmp.write_bytes(data)
        tmp.replace(paths[name])
    return dict(document["files"])


__all__ = ["OUTPUT_FILES", "PPO_FLOOR_CELLS", "PPO_FLOOR_SR", "TRILEMMA_CR_CEILING", "TRIVIAL_MARGIN", "curves_png",
           "evaluate_floors", "markdown", "write_outputs"]
