"""The report's figures: matplotlib PNGs, headless (Agg) and without the Software stamp, so the same
artifacts give the same bytes on the same platform."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hcrmp_data.names import RATE_METRICS

if TYPE_CHECKING:
    from hcrmp_data.store import Artifact


def weights_png(hints: Artifact, path: Path, dpi: int) -> None:
    """Raw vs anchored safety weight per hinted scenario class (how CSA anchoring moves the LLM's weights)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = hints.table("hints", columns=["status", "scenario_class", "safety", "raw_safety"]).to_pylist()
    ok = [r for r in table if r["status"] == "ok" and r["scenario_class"] and r["safety"] is not None]
    classes = sorted({r["scenario_class"] for r in ok})
    fig, ax = plt.subplots(figsize=(8, 3.4), constrained_layout=True)
    raw = [[r["raw_safety"] for r in ok if r["scenario_class"] == c and r["raw_safety"] is not None] for c in classes]
    anchored = [[r["safety"] for r in ok if r["scenario_class"] == c] for c in classes]
    pos = list(range(len(classes)))
    if classes:
        ax.boxplot(raw, positions=[p - 0.18 for p in pos], widths=0.3, patch_artist=True,
                   boxprops={"facecolor": "#c6dbef"}, medianprops={"color": "black"}, showfliers=False)
        ax.boxplot(anchored, positions=[p + 0.18 for p in pos], widths=0.3, patch_artist=True,
                   boxprops={"facecolor": "#fd8d3c"}, medianprops={"color": "black"}, showfliers=False)
    ax.set_xticks(pos, classes, fontsize=8)
    ax.set_ylabel("safety weight")
    ax.set_ylim(0, 1)
    ax.set_title(f"{hints.id}: LLM safety weight (blue: raw, orange: anchored to KB priors)", fontsize=9)
    fig.savefig(path, dpi=dpi, format="png", metadata={"Software": None})
    plt.close(fig)


def curves_png(checkpoints: Sequence[tuple[str, Artifact]], path: Path, dpi: int) -> None:
    """Mean episode return per update against env steps, one line per checkpoint (by stage), one panel per cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = sorted({(a.config["scenario"], a.config["density"]) for _, a in checkpoints})
    fig, axes = plt.subplots(1, len(cells), figsize=(5.5 * len(cells), 3.6), constrained_layout=True, squeeze=False)
    methods = sorted({a.config["method"] for _, a in checkpoints})
    colors = {m: plt.get_cmap("tab10")(i % 10) for i, m in enumerate(methods)}
    for ax, (scenario, density) in zip(axes[0], cells, strict=True):
        for stage, artifact in checkpoints:
            if (artifact.config["scenario"], artifact.config["density"]) != (scenario, density):
                continue
            parts = stage.split("/")  # train/<method>/<scenario>/<density>/seed<N>[/rate-R]
            label = "/".join([parts[1], *parts[4:]])
            curve = artifact.table("curve", columns=["env_steps", "mean_return"]).to_pylist()
            xs = [r["env_steps"] for r in curve if r["mean_return"] is not None and math.isfinite(r["mean_return"])]
            ys = [r["mean_return"] for r in curve if r["mean_return"] is not None and math.isfinite(r["mean_return"])]
            ax.plot(xs, ys, marker="o", markersize=2, color=colors[artifact.config["method"]],
                    label=label)
        ax.set_title(f"{scenario}, {density}", fontsize=9)
        ax.set_xlabel("env steps")
        ax.set_ylabel("mean episode return")
        ax.legend(fontsize=6, ncol=2)
    fig.savefig(path, dpi=dpi, format="png", metadata={"Software": None})
    plt.close(fig)


def returns_png(evals: Sequence[Artifact], path: Path, dpi: int) -> None:
    """Distribution of evaluation episode returns per method (the paper's Figure 4), one panel per eval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(evals), figsize=(5.5 * len(evals), 3.6), constrained_layout=True, squeeze=False)
    for ax, artifact in zip(axes[0], evals, strict=True):
        episodes = artifact.table("episodes", columns=["method", "return"]).to_pylist()
        methods = sorted({e["method"] for e in episodes})
        data = [[e["return"] for e in episodes if e["method"] == m] for m in methods]
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(methods) + 1), methods, rotation=30, ha="right", fontsize=7)
        ax.set_ylabel("episode return")
        ax.set_title(f"{artifact.config['scenario']}, {artifact.config['density']} ({artifact.id})", fontsize=8)
    fig.savefig(path, dpi=dpi, format="png", metadata={"Software": None})
    plt.close(fig)


def sweep_png(rows: Sequence[dict[str, Any]], path: Path, dpi: int) -> None:
    """SR and CR against the surrogate's hallucination rate, one line per method and evaluated cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    keys = sorted({(r["method"], r["scenario"], r["density"]) for r in rows})
    for ax, metric in zip(axes, RATE_METRICS, strict=True):
        for method, scenario, density in keys:
            key = (method, scenario, density)
            mine = sorted((r for r in rows if (r["method"], r["scenario"], r["density"]) == key),
                          key=lambda r: r["rate"])
            low = [r[metric] - r[f"{metric}_lo"] for r in mine]
            high = [r[f"{metric}_hi"] - r[metric] for r in mine]
            ax.errorbar([r["rate"] for r in mine], [r[metric] for r in mine], yerr=[low, high],
                        marker="o", capsize=3, label=f"{method} ({scenario}, {density})")
        ax.axvline(0.4205, color="#888888", linestyle=":", linewidth=0.8)
        ax.set_xlabel("surrogate hallucination rate (dotted: the paper's measured 0.42)")
        ax.set_ylabel(f"{metric} (%)")
        ax.set_ylim(-5, 105)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=dpi, format="png", metadata={"Software": None})
    plt.close(fig)
