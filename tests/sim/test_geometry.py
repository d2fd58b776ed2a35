"""Exact geometry: box overlap, line-of-sight occlusion, lane-relative positions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hcrmp_data.errors import SimulationError
from hcrmp_data.sim.geometry import RoadGeometry, box_overlap, visible_mask
from hcrmp_data.sim.networks import net_path

EGO = (0.0, 0.0, 0.0, 2.25, 0.9)


def test_overlap_axis_aligned_and_separated() -> None:
    others = np.array([
        [4.0, 0.0, 0.0, 2.25, 0.9],   # overlaps by 0.5 m longitudinally
        [4.6, 0.0, 0.0, 2.25, 0.9],   # 0.1 m gap
        [0.0, 1.7, 0.0, 2.25, 0.9],   # side by side, 0.1 m overlap
        [0.0, 1.9, 0.0, 2.25, 0.9],   # side by side, 0.1 m apart
    ])
    assert [box_overlap(EGO, tuple(o)) for o in others] == [True, False, True, False]


def test_overlap_rotated_box_near_corner() -> None:
    # a box rotated 45 degrees whose corner points at the ego's front-left corner
    half_diag = math.hypot(0.5, 0.5)
    inside = np.array([[2.25 + half_diag - 0.05, 0.9, math.pi / 4, 0.5, 0.5]])
    outside = np.array([[2.25 + half_diag + 0.05, 0.9 + 0.0, math.pi / 4, 0.5, 0.5]])
    assert box_overlap(EGO, tuple(inside[0])) and box_overlap(tuple(inside[0]), EGO)
    assert not box_overlap(EGO, tuple(outside[0])) and not box_overlap(tuple(outside[0]), EGO)


def test_target_behind_a_box_is_hidden_and_beside_it_visible() -> None:
    eye = (0.0, 0.0)
    wall = np.array([10.0, 0.0, 0.0, 2.0, 1.5])
    hidden = np.array([20.0, 0.0, 0.0, 0.25, 0.25])
    beside = np.array([20.0, 6.0, 0.0, 0.25, 0.25])
    boxes = np.stack([hidden, beside, wall])
    vis = visible_mask(eye, boxes, boxes, targets_lead_occluders=True)
    assert vis.tolist() == [False, True, True]  # the wall itself is visible (it does not hide itself)


def test_partly_hidden_target_is_visible_by_a_corner() -> None:
    eye = (0.0, 0.0)
    wall = np.array([[10.0, 0.0, 0.0, 1.0, 1.0]])
    # centre hidden, but its left corners stick out past the wall's shadow
    target = np.array([[20.0, 1.5, 0.0, 2.25, 0.9]])
    assert visible_mask(eye, target, wall)[0]


def test_locate_on_overtaking_network() -> None:
    geo = RoadGeometry(net_path("overtaking"))
    lane, on_road = geo.locate(500.0, 1.6 + 0.4)
    assert on_road and lane.index == 0 and lane.num_lanes == 2
    assert lane.offset == pytest.approx(0.4) and lane.heading == pytest.approx(0.0)
    lane, on_road = geo.locate(500.0, 5.5)
    assert lane.index == 1 and on_road
    _, on_road = geo.locate(500.0, -2.0)
    assert not on_road


def test_acceleration_lane_end_distance() -> None:
    geo = RoadGeometry(net_path("merging"))
    lane, on_road = geo.locate(400.0, -1.6)
    assert on_road and lane.lane_id == "accel_0"
    assert lane.to_lane_end == pytest.approx(46.0, abs=0.1)  # the lane ends at x = 446
    lane, _ = geo.locate(400.0, 1.6)
    assert lane.to_lane_end == 200.0  # mainline continues


def test_broken_network_file_is_a_clear_error(tmp_path) -> None:  # noqa: ANN001
    bad = tmp_path / "broken.net.xml"
    bad.write_text("<net><edge id='a'><lane id='a_0' shape='0,0 10")
    with pytest.raises(SimulationError, match="broken.net.xml"):
        RoadGeometry(bad)
