"""CSA: anchor the LLM's raw critic weights to the priors of the passages retrieved for its prompt.

Rule: the top-k passages' weight priors are intersected in rank order (a prior that contradicts the
better-ranked ones is skipped, ``kb.priors.combine_priors``), and the raw weights are projected
(Euclidean) onto that feasible set of the simplex. Weights the rules already allow are unchanged; a
hallucinated "comfort first" next to an emergency-braking rule is pulled back to the rule's bounds.
Without retrieval (the ``hcrmp-no-csa`` ablation) there is nothing to anchor to: anchored = raw.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from hcrmp_data.kb.priors import ATTRIBUTES, WeightPrior, combine_priors


def anchor(raw: Mapping[str, float], priors: Sequence[WeightPrior]) -> dict[str, float]:
    """The anchored weights (sum one, within every bound of the combined prior)."""
    if not priors:
        return {a: float(raw[a]) for a in ATTRIBUTES}
    return combine_priors(priors).project(raw)


def prior_centre(priors: Sequence[WeightPrior]) -> dict[str, float]:
    """The point of the combined prior closest to equal weights: what the rules alone suggest."""
    equal = {a: 1.0 / len(ATTRIBUTES) for a in ATTRIBUTES}
    return combine_priors(priors).project(equal) if priors else equal
