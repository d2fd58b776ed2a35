"""CSA: anchor the LLM's raw critic weights to the priors of the passages retrieved for its prompt.

Rule: the top-k passages' weight priors are intersected in rank order (a prior that contradicts the
better-ranked ones is skipped, ``kb.priors.combine_priors``), and the raw weights are projected
(Euclidean) onto that feasible set of the simplex. Weights the rules already allow are unchanged; a
hallucinated "comfort first" next to an emergency-braking rule is pulled back to the rule's bounds.
Without retrieval (the ``hcrmp-no-csa`` ablation) there is nothing to anchor to: anchored = raw.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from hcrmp_data.kb.priors import WeightPrior, combine_priors
from hcrmp_data.names import COMPONENTS


def anchor(raw: Mapping[str, float], priors: Sequence[WeightPrior]) -> dict[str, float]:
    """The anchored weights (sum one, within every bound of the combined prior)."""
    if not priors:
        return {a: float(raw[a]) for a in COMPONENTS}
    return project(combine_priors(priors), raw)


def project(prior: WeightPrior, weights: Mapping[str, float]) -> dict[str, float]:
    """``prior.project(weights)`` solved exactly instead of by 200 bisection steps (~50x faster).

    ``w_i(t) = clip(v_i - t, lo_i, hi_i)`` and ``sum_i w_i(t)`` is piecewise linear and non-increasing
    in ``t`` with breakpoints ``v_i - hi_i`` and ``v_i - lo_i``: find the piece where the sum crosses
    one and solve that linear piece. Same answer as ``WeightPrior.project`` to ~1e-12 (a test pins it).
    """
    v = [float(weights[a]) for a in COMPONENTS]
    lo, hi = prior.lo, prior.hi

    def total(t: float) -> float:
        return sum(min(h, max(low, x - t)) for x, low, h in zip(v, lo, hi, strict=True))

    points = sorted({x - h for x, h in zip(v, hi, strict=True)} | {x - low for x, low in zip(v, lo, strict=True)})
    # total(points[0]) = sum(hi) >= 1 and total(points[-1]) = sum(lo) <= 1 for any valid prior
    t = points[-1]
    for a, b in zip(points, points[1:], strict=False):
        fa, fb = total(a), total(b)
        if fa >= 1.0 >= fb:
            t = a if fa == fb else a + (fa - 1.0) * (b - a) / (fa - fb)
            break
    out = [min(h, max(low, x - t)) for x, low, h in zip(v, lo, hi, strict=True)]
    residue = 1.0 - sum(out)
    for i in range(len(out)):  # the last rounding residue goes to a coordinate with slack
        if lo[i] - 1e-12 <= out[i] + residue <= hi[i] + 1e-12:
            out[i] = min(hi[i], max(lo[i], out[i] + residue))
            break
    return dict(zip(COMPONENTS, out, strict=True))


def prior_centre(priors: Sequence[WeightPrior]) -> dict[str, float]:
    """The point of the combined prior closest to equal weights: what the rules alone suggest."""
    equal = {a: 1.0 / len(COMPONENTS) for a in COMPONENTS}
    return combine_priors(priors).project(equal) if priors else equal
