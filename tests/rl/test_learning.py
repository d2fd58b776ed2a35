"""Learning is a behaviour: a short ppo run on an easy cell must drive better at its end than at its start.

One run of 24 updates with the shared defaults (4 envs x 256 steps: 24,576 env steps, 44 s on the
quiet 2-core machine, about 2.5 min under load) on overtaking at low density, read from the
checkpoint's curve table. Measured here (seed 0, version 9: the steering noise correlated, annealed over
the first 18 updates; 80 s under load): over the first 2 updates 89% of the episodes leave the road and the
mean return is -8.9; over the last 8, 4% and +3.0. Version 7 (observation normalisation) gave 88% -> 5% and
-8.5 -> -0.7.
It learns faster than version 5 did (over the first 4 updates 64% off the road, 87% in version 5), so
the start is the first 2 updates. Version 5 (one throttle/brake gain, scripted-prefix starts) gave 87% ->
12% and -8.1 -> -1.4 over the first 4 and the last 8; version 4 86% -> 0% and -9.2 -> -6.6. The
learner and reward before issue 13 gave, on the same run, 89% off the road at the start, still 53%
over the last 8 updates, and a return that fell from -11.8 to -15.6: both assertions below fail on it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hcrmp_data.rl.config import TrainConfig
from hcrmp_data.rl.train_stage import train_checkpoint


def test_a_short_ppo_run_learns_to_stay_on_the_road(tmp_path: Path) -> None:
    config = TrainConfig(method="ppo", scenario="overtaking", density="low", steps=24 * 1024, seed=0)
    result = train_checkpoint(tmp_path, config)
    curve = result.artifact.table("curve").to_pydict()
    off_road, returns = np.array(curve["share_off_road"]), np.array(curve["mean_return"])
    start, end = slice(0, 2), slice(-8, None)
    assert np.nanmean(off_road[start]) > 0.7, off_road  # the starting policy leaves the road
    assert np.nanmean(off_road[end]) < 0.2, off_road
    assert np.nanmean(returns[end]) > np.nanmean(returns[start]) + 1.5, returns
