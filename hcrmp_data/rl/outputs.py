"""Writers of the human-readable outputs: the learning-curve PNG, TensorBoard events, metrics Markdown/CSV.

They turn rows the stages have already computed into bytes, and add nothing that would make the
same inputs give other bytes (no timestamps or versions in the PNG, wall times kept out of artifacts).
"""

from __future__ import annotations

import importlib.util
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.names import METRIC_NAMES

if TYPE_CHECKING:
    from hcrmp_data.rl.methods import Method


def curve_png(rows: Sequence[dict[str, Any]], method: Method, hint_columns: Mapping[str, str]) -> bytes:
    """The learning curve as PNG bytes (Agg backend, no timestamp or version metadata).

    Args:
        hint_columns: lookup outcome -> its share column in ``rows``, one line each on the hint
            panel (drawn for hint methods only).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["env_steps"] for r in rows]
    fig, axes = plt.subplots(1, 2 if method.needs_hints else 1, figsize=(9 if method.needs_hints else 5, 3.2),
                             squeeze=False)
    ax = axes[0][0]
    ax.plot(steps, [r["mean_return"] for r in rows], marker=".")
    ax.set_xlabel("env steps")
    ax.set_ylabel("mean episode return")
    ax.set_title(f"{method.name}: learning curve")
    ax.grid(alpha=0.3)
    if method.needs_hints:
        ax2 = axes[0][1]
        for outcome, column in hint_columns.items():
            ax2.plot(steps, [r.get(column, math.nan) for r in rows], label=outcome)
        ax2.set_xlabel("env steps")
        ax2.set_ylabel("share of hint lookups")
        ax2.set_ylim(0, 1)
        ax2.legend(fontsize=7)
        ax2.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def write_tensorboard(target: Path, rows: Sequence[dict[str, Any]]) -> str:
    """Event files outside the artifact (they hold wall times), only when tensorboard is installed.

    Returns the line the checkpoint's summary records about them.
    """
    if importlib.util.find_spec("tensorboard") is None:
        return "not written: the tensorboard package is not installed"
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(str(target)) as tb:
        for r in rows:
            for key, value in r.items():
                if key not in ("update", "env_steps") and isinstance(value, (int, float)) and math.isfinite(value):
                    tb.add_scalar(key, value, r["env_steps"])
    return f"written to {target} (outside the artifact: event files hold wall-clock times)"


def metrics_markdown(rows: Sequence[dict[str, Any]], confidence: float) -> str:
    """The metrics table as Markdown (``metrics.md`` and what ``hcrmp-data eval`` prints)."""
    units = {"SR": "%", "CR": "%", "AS": "m/s", "TD": "m", "TS": "s", "SV": "m/s", "AV": "m/s^2"}
    head = "| method | paper row | seeds x episodes | " + " | ".join(f"{m} ({units[m]})" for m in METRIC_NAMES) + " |"
    lines = [head, "|" + "---|" * (3 + len(METRIC_NAMES))]
    for r in rows:
        cells = [f"{r[m]:.2f} [{r[m + '_lo']:.2f}, {r[m + '_hi']:.2f}]" for m in METRIC_NAMES]
        lines.append(f"| {r['method']} | {r['paper_row'] or '-'} | {r['seeds']} x {r['episodes']} | "
                     + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"Mean [{int(confidence * 100)}% CI]; CIs from a bootstrap over training seeds then episodes "
                 f"('episodes' only when one seed). Scenario {rows[0]['scenario'] if rows else '-'}, "
                 f"density {rows[0]['density'] if rows else '-'}. SR + CR need not be 100 (timeouts, off-road).")
    return "\n".join(lines) + "\n"


def metrics_csv(rows: Sequence[dict[str, Any]]) -> str:
    """The metrics table as CSV, floats as ``repr`` so the file round-trips them exactly."""
    import csv

    if not rows:
        return ""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


__all__ = ["curve_png", "metrics_csv", "metrics_markdown", "write_tensorboard"]
