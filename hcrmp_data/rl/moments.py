"""Running mean and variance, merged one batch at a time (Chan et al.'s parallel rule, as SB3's ``RunningMeanStd``).

One home for the rule that both running statistics of the learner use: the return scale of reward
normalisation (``advantages.ReturnScale``, Python floats) and the observation statistics
(``networks.ObservationNormalizer``, float64 tensors).
"""

from __future__ import annotations

from typing import TypeVar

T = TypeVar("T")


def merge_moments(mean: T, var: T, count: T, batch_mean: T, batch_var: T, n: int) -> tuple[T, T, T]:
    """The ``(mean, var, count)`` of the samples behind ``(mean, var, count)`` and a batch of ``n`` samples with
    ``batch_mean`` and (biased) ``batch_var``; elementwise, so floats, arrays and tensors alike."""
    total = count + n
    delta = batch_mean - mean
    merged_var = (var * count + batch_var * n + delta**2 * count * n / total) / total
    return mean + delta * n / total, merged_var, total
