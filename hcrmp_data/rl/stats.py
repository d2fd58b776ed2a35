"""Statistics of the train and eval stages: bootstrap CIs, the metrics rows, a curve's last finite value.

Purely numeric on plain rows (numpy, no SUMO or torch), so the figures can be recomputed from a
stored ``eval`` artifact's ``episodes`` table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from hcrmp_data.names import METRIC_NAMES, RATE_METRICS
from hcrmp_data.rl.methods import get_method
from hcrmp_data.seeding import derive_seed

if TYPE_CHECKING:
    from hcrmp_data.rl.config import EvalConfig


def bootstrap_ci(values: np.ndarray, resamples: int, confidence: float, seed: int) -> tuple[float, float, float]:
    """(mean, lo, hi) of ``values [seeds, episodes]``: resample seeds, then episodes within each.

    With one seed this is the ordinary episode bootstrap (the table says so in its ``ci`` column).
    """
    from hcrmp_data.seeding import rng

    v = np.asarray(values, np.float64)
    S, E = v.shape
    g = rng(seed, "bootstrap")
    pick_s = g.integers(S, size=(resamples, S))
    pick_e = g.integers(E, size=(resamples, S, E))
    means = v[pick_s[:, :, None], pick_e].mean(axis=(1, 2))
    alpha = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(means, [alpha, 1.0 - alpha])
    return float(v.mean()), float(lo), float(hi)


def metrics_rows(episodes: Sequence[dict[str, Any]], scenario: str, density: str,
                 config: EvalConfig) -> list[dict[str, Any]]:
    """One metrics row per method: means and bootstrap CIs (SR and CR in percent)."""
    rows = []
    for method_name in sorted({e["method"] for e in episodes}):
        mine = [e for e in episodes if e["method"] == method_name]
        by_seed: dict[int, list[dict[str, Any]]] = {}
        for e in sorted(mine, key=lambda e: (e["train_seed"], e["checkpoint"], e["episode"])):
            by_seed.setdefault(int(e["train_seed"]), []).append(e)
        n_eps = min(len(v) for v in by_seed.values())
        row: dict[str, Any] = {"method": method_name, "paper_row": get_method(method_name).paper_row,
                               "scenario": scenario, "density": density, "seeds": len(by_seed), "episodes": n_eps,
                               "ci": "seeds+episodes" if len(by_seed) > 1 else "episodes"}
        for m in METRIC_NAMES:
            scale = 100.0 if m in RATE_METRICS else 1.0
            matrix = np.array([[scale * e[m] for e in eps[:n_eps]] for eps in by_seed.values()])
            mean, lo, hi = bootstrap_ci(matrix, config.bootstrap, config.confidence,
                                        derive_seed(0, "bootstrap", method_name, m))
            row.update({m: mean, f"{m}_lo": lo, f"{m}_hi": hi})
        rows.append(row)
    return rows


def last_finite(values: Sequence[float | None]) -> float | None:
    """The last finite value: a run's final mean return skips updates in which no episode ended (NaN)."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return float(finite[-1]) if finite else None


__all__ = ["bootstrap_ci", "last_finite", "metrics_rows"]
