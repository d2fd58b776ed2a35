"""The paper's per-episode metrics, accumulated step by step.

    SR  success: reached the goal without collision or leaving the road, within the time limit (0/1)
    CR  collision: the ego's box overlapped a vehicle, pedestrian, parked car or obstacle (0/1)
    AS  average speed over the episode's steps (m/s)
    TD  total distance travelled along the ego's path (m)
    TS  episode duration (s): steps x 0.1 s
    SV  standard deviation of the ego's speed over the episode (m/s)
    AV  standard deviation of the ego's longitudinal acceleration over the episode (m/s^2)

Tables report SR and CR as percentages of episodes and the others as means over episodes.
An episode may also end off-road or by timeout, so SR + CR need not be 100.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hcrmp_data.names import METRIC_NAMES


@dataclass
class EpisodeMetrics:
    """Running sums for one episode (O(1) per step)."""

    dt: float
    steps: int = 0
    distance: float = 0.0
    _v_sum: float = 0.0
    _v_sq: float = 0.0
    _a_sum: float = 0.0
    _a_sq: float = 0.0
    outcome: str = field(default="running")

    def add(self, speed: float, accel: float, distance: float) -> None:
        self.steps += 1
        self.distance += distance
        self._v_sum += speed
        self._v_sq += speed * speed
        self._a_sum += accel
        self._a_sq += accel * accel

    def summary(self) -> dict[str, float]:
        """The seven metrics of the finished episode."""
        n = max(self.steps, 1)
        mean_v = self._v_sum / n
        mean_a = self._a_sum / n
        return {
            "SR": 1.0 if self.outcome == "success" else 0.0,
            "CR": 1.0 if self.outcome == "collision" else 0.0,
            "AS": mean_v,
            "TD": self.distance,
            "TS": self.steps * self.dt,
            "SV": math.sqrt(max(self._v_sq / n - mean_v * mean_v, 0.0)),
            "AV": math.sqrt(max(self._a_sq / n - mean_a * mean_a, 0.0)),
        }


def aggregate(episodes: list[dict[str, float]]) -> dict[str, float]:
    """Table row over episodes: SR and CR in percent, the rest as means."""
    n = len(episodes)
    if n == 0:
        return {name: float("nan") for name in METRIC_NAMES}
    row = {name: sum(e[name] for e in episodes) / n for name in METRIC_NAMES}
    row["SR"] *= 100.0
    row["CR"] *= 100.0
    return row
