"""What a hints artifact's hallucinations were, and what anchoring (CSA) did to them: measured, not set.

The surrogate hallucinates at the rate its config sets, so its overall hallucinated share restates a
setting. What is measured is how the hallucinations fall: per scenario and per kind (a response may carry
two kinds), and what anchoring does to the ones that change the weights (``WEIGHT_KINDS``).

Anchoring's effect is judged against the clean-noise band: how far a clean response's weights lie from
the other clean responses to the same prompt. A clean response's distance is the largest of its three
weights' differences from the mean of the other clean responses to its prompt (leave-one-out); the band
``r`` is the 95th percentile of those distances over every clean response that has another beside it. A
weight hallucination is *outside* when its distance to the mean of its prompt's clean responses exceeds
``r``. Raw weights are judged by the raw band, anchored weights by the anchored band (anchoring narrows
the clean responses' spread too); *moved back* counts those outside raw and inside anchored, *pushed out*
the reverse, and the mean distances say how far the weight hallucinations lie, before and after. A
prompt with no clean response gives no reference and is not judged. Real LLMs' responses carry no
hallucination flag (null): nothing here is measured for them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from hcrmp_data.hints.config import HALLUCINATION_KINDS
from hcrmp_data.names import COMPONENTS

WEIGHT_KINDS = ("skewed_weights", "inverted_weights")  # the kinds that change the response's weights
BAND_QUANTILE = 95.0  # percentile of the clean responses' leave-one-out distances that bounds the band
COLUMNS = ("prompt_hash", "scenario", "status", "hallucinated", "hallucination_kinds",
           *COMPONENTS, *(f"raw_{w}" for w in COMPONENTS))  # the hints table's columns read here


def hallucination_audit(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Realised hallucination shares per scenario and kind, and anchoring against the clean-noise band.

    ``rows``: the hints table's rows (at least ``COLUMNS``). Returns ``{"flagged": bool, "by_scenario":
    [...], "anchoring": {...}}``; ``flagged`` is False (and the rest empty) when no row carries a flag.
    """
    flagged = [r for r in rows if r["hallucinated"] is not None]
    if not flagged:
        return {"flagged": False, "by_scenario": [], "anchoring": {}}
    return {"flagged": True, "by_scenario": _by_scenario(flagged),
            "anchoring": _anchoring([r for r in flagged if r["status"] == "ok"])}


def _by_scenario(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["scenario"], []).append(r)
    groups["all"] = list(rows)
    out = []
    for scenario, group in groups.items():
        kinds = [set(r["hallucination_kinds"] or ()) for r in group]
        out.append({"scenario": scenario, "responses": len(group),
                    "hallucinated": sum(bool(r["hallucinated"]) for r in group) / len(group),
                    "kinds": {k: sum(k in ks for ks in kinds) / len(group) for k in HALLUCINATION_KINDS}})
    return out


def _weights(row: Mapping[str, Any], prefix: str) -> np.ndarray:
    return np.array([row[f"{prefix}{w}"] for w in COMPONENTS], dtype=np.float64)


def _band(clean: Mapping[str, list[np.ndarray]]) -> float:
    """The BAND_QUANTILE of every clean response's leave-one-out distance to its prompt's other clean ones."""
    distances = []
    for weights in clean.values():
        if len(weights) < 2:
            continue
        stack = np.stack(weights)
        total = stack.sum(axis=0)
        for w in stack:
            others = (total - w) / (len(stack) - 1)
            distances.append(float(np.abs(w - others).max()))
    return float(np.percentile(distances, BAND_QUANTILE)) if distances else float("nan")


def _anchoring(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    is_weight = [bool(set(r["hallucination_kinds"] or ()) & set(WEIGHT_KINDS)) for r in rows]
    out: dict[str, Any] = {"weight_hallucinations": sum(is_weight)}
    judged: dict[str, np.ndarray] = {}
    for prefix, name in (("raw_", "raw"), ("", "anchored")):
        clean: dict[str, list[np.ndarray]] = {}
        for r in rows:
            if not r["hallucinated"]:
                clean.setdefault(r["prompt_hash"], []).append(_weights(r, prefix))
        band = _band(clean)
        means = {h: np.mean(ws, axis=0) for h, ws in clean.items()}
        distance = np.array([float(np.abs(_weights(r, prefix) - means[r["prompt_hash"]]).max())
                             for r, w in zip(rows, is_weight, strict=True) if w and r["prompt_hash"] in means])
        out[f"band_{name}"] = band
        out[f"mean_distance_{name}"] = float(distance.mean()) if distance.size else float("nan")
        judged[name] = distance > band
    raw, anchored = judged["raw"], judged["anchored"]
    out.update({"judged": int(raw.size), "outside_raw": int(raw.sum()), "outside_anchored": int(anchored.sum()),
                "moved_back": int((raw & ~anchored).sum()), "pushed_out": int((~raw & anchored).sum())})
    return out


__all__ = ["COLUMNS", "WEIGHT_KINDS", "hallucination_audit"]
