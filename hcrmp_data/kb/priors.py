"""Structured priors on the critic weights (safety, efficiency, comfort) that KB passages carry.

The CSA asks the LLM for weights ``lambda`` in [0, 1] that sum to one. Each passage states what its rule
implies for them as per-attribute bounds ``[lo, hi]``; the hint pipeline combines the priors of the
retrieved passages and projects the LLM's raw weights onto the combined feasible set, which is how the
knowledge base "anchors" the weights.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hcrmp_data.config import unknown_and_missing
from hcrmp_data.names import COMPONENTS

_EPS = 1e-9


class PriorError(ValueError):
    """A prior is malformed or infeasible; the message says which attribute and why."""


@dataclass(frozen=True)
class WeightPrior:
    """Per-attribute bounds on the critic weights; feasible set = the box intersected with the simplex."""

    lo: tuple[float, float, float]  # lower bound per attribute, in COMPONENTS order
    hi: tuple[float, float, float]  # upper bound per attribute, in COMPONENTS order

    def __post_init__(self) -> None:
        if len(self.lo) != len(COMPONENTS) or len(self.hi) != len(COMPONENTS):
            raise PriorError(f"a prior needs {len(COMPONENTS)} bounds, one per attribute {COMPONENTS}")
        for name, lo, hi in zip(COMPONENTS, self.lo, self.hi, strict=True):
            if not (0.0 <= lo <= 1.0 and 0.0 <= hi <= 1.0):
                raise PriorError(f"{name}: bounds [{lo}, {hi}] must lie in [0, 1]")
            if lo > hi:
                raise PriorError(f"{name}: lower bound {lo} is above upper bound {hi}")
        if sum(self.lo) > 1.0 + _EPS:
            raise PriorError(
                f"lower bounds sum to {sum(self.lo):.3f} > 1, so no weights summing to one satisfy them; "
                "lower some minimum"
            )
        if sum(self.hi) < 1.0 - _EPS:
            raise PriorError(
                f"upper bounds sum to {sum(self.hi):.3f} < 1, so no weights summing to one satisfy them; "
                "raise some maximum"
            )

    @classmethod
    def unconstrained(cls) -> WeightPrior:
        """The prior that allows every weight vector on the simplex."""
        return cls(lo=(0.0, 0.0, 0.0), hi=(1.0, 1.0, 1.0))

    @classmethod
    def from_json(cls, data: Any) -> WeightPrior:
        """Parse ``{"safety": [lo, hi], ...}``; omitted attributes are unbounded ``[0, 1]``."""
        if not isinstance(data, Mapping):
            raise PriorError('expected an object such as {"safety": [0.5, 1.0]}')
        if not data:
            raise PriorError('is empty: bound at least one attribute, e.g. {"safety": [0.4, 1.0]}')
        unknown = sorted(set(data) - set(COMPONENTS))
        if unknown:
            raise PriorError(f"unknown attribute {unknown[0]!r}; attributes are {', '.join(COMPONENTS)}")
        lo = [0.0, 0.0, 0.0]
        hi = [1.0, 1.0, 1.0]
        for i, name in enumerate(COMPONENTS):
            if name not in data:
                continue
            pair = data[name]
            if (
                not isinstance(pair, (list, tuple))
                or len(pair) != 2
                or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in pair)
            ):
                raise PriorError(f"{name}: expected [lo, hi] with two numbers, got {pair!r}")
            lo[i], hi[i] = float(pair[0]), float(pair[1])
        return cls(lo=(lo[0], lo[1], lo[2]), hi=(hi[0], hi[1], hi[2]))

    def to_json(self) -> dict[str, list[float]]:
        """The bounded attributes only, as ``{"safety": [lo, hi]}`` (the inverse of ``from_json``)."""
        out: dict[str, list[float]] = {}
        for name, lo, hi in zip(COMPONENTS, self.lo, self.hi, strict=True):
            if lo > 0.0 or hi < 1.0:
                out[name] = [lo, hi]
        return out

    def contains(self, weights: Mapping[str, float], tol: float = 1e-6) -> bool:
        """Whether ``weights`` (summing to one) satisfy every bound."""
        vec = _as_vector(weights)
        if abs(sum(vec) - 1.0) > tol:
            return False
        return all(lo - tol <= w <= hi + tol for w, lo, hi in zip(vec, self.lo, self.hi, strict=True))

    def intersect(self, other: WeightPrior) -> WeightPrior | None:
        """The tighter of both bounds per attribute, or None when the two priors contradict each other."""
        lo = tuple(max(a, b) for a, b in zip(self.lo, other.lo, strict=True))
        hi = tuple(min(a, b) for a, b in zip(self.hi, other.hi, strict=True))
        try:
            return WeightPrior(lo=lo, hi=hi)  # type: ignore[arg-type]
        except PriorError:
            return None

    def project(self, weights: Mapping[str, float]) -> dict[str, float]:
        """The feasible weights closest (Euclidean) to ``weights``: how the CSA anchors raw LLM weights.

        Solves ``min ||w - v||`` over ``lo <= w <= hi, sum(w) = 1`` exactly: ``w_i = clip(v_i - t)``
        with the scalar ``t`` found by bisection (the sum is monotone in ``t``).
        """
        vec = _as_vector(weights)
        lo_t = min(v - h for v, h in zip(vec, self.hi, strict=True)) - 1.0
        hi_t = max(v - lo for v, lo in zip(vec, self.lo, strict=True)) + 1.0
        for _ in range(200):
            mid = 0.5 * (lo_t + hi_t)
            total = sum(self._clip(vec, mid))
            if total > 1.0:
                lo_t = mid
            else:
                hi_t = mid
        out = self._clip(vec, 0.5 * (lo_t + hi_t))
        # Remove the last bisection residue on a coordinate with slack, so the sum is exactly one.
        residue = 1.0 - sum(out)
        for i in range(len(out)):
            if self.lo[i] - _EPS <= out[i] + residue <= self.hi[i] + _EPS:
                out[i] = min(self.hi[i], max(self.lo[i], out[i] + residue))
                break
        return dict(zip(COMPONENTS, out, strict=True))

    def _clip(self, vec: Sequence[float], t: float) -> list[float]:
        return [min(h, max(lo, v - t)) for v, lo, h in zip(vec, self.lo, self.hi, strict=True)]


def combine_priors(priors: Sequence[WeightPrior]) -> WeightPrior:
    """Intersect priors in rank order; a prior that contradicts the higher-ranked ones is skipped.

    Skipping (rather than failing) matters because retrieval can return passages whose bounds conflict,
    e.g. a comfort guideline next to an emergency-braking rule; the better-ranked passage wins.
    """
    combined = WeightPrior.unconstrained()
    for prior in priors:
        merged = combined.intersect(prior)
        if merged is not None:
            combined = merged
    return combined


def _as_vector(weights: Mapping[str, float]) -> list[float]:
    unknown, missing = unknown_and_missing(weights, COMPONENTS)
    if unknown:
        raise PriorError(f"unknown attribute {unknown!r}; attributes are {', '.join(COMPONENTS)}")
    if missing:
        raise PriorError(f"missing weight for {missing!r}: give all of {', '.join(COMPONENTS)}")
    return [float(weights[name]) for name in COMPONENTS]
