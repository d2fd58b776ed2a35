"""Traffic plans: fully determined by the seed, densities that mean what they say."""

from __future__ import annotations

import pytest

from hcrmp_data.errors import ConfigError
from hcrmp_data.sim.scenarios import DENSITY_TABLE, SCENARIOS, make_plan


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_same_seed_same_plan_other_seed_other_plan(scenario: str) -> None:
    assert make_plan(scenario, "medium", 7) == make_plan(scenario, "medium", 7)
    assert make_plan(scenario, "medium", 7) != make_plan(scenario, "medium", 8)


def test_density_orders_vehicle_counts() -> None:
    counts = [len([v for v in make_plan("trilemma", d, 3).vehicles if v.depart_time == 0]) for d in DENSITY_TABLE]
    assert counts[0] < counts[1] < counts[2]


def test_special_actors_per_scenario() -> None:
    assert any(v.vid == "slow.0" and not v.lane_changes for v in make_plan("overtaking", "low", 1).vehicles)
    assert make_plan("trilemma", "low", 1).obstacle is not None
    ped = make_plan("occluded_pedestrian", "low", 1)
    assert ped.pedestrian is not None and ped.parked
    # a parked car stands right before the pedestrian: the occluder
    assert min(abs(ped.pedestrian.x - 0.6 - 2.25 - x) for x, _ in ped.parked) < 1e-9


def test_unknown_names_are_errors_naming_the_choices() -> None:
    with pytest.raises(ConfigError, match="unknown scenario 'roundabout'.*overtaking"):
        make_plan("roundabout", "low", 0)
    with pytest.raises(ConfigError, match="unknown density 'extreme'.*medium"):
        make_plan("merging", "extreme", 0)
