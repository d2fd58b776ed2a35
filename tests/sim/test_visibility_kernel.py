"""The sight-line kernels (C and plain Python) against numpy's ``visible_mask`` (bit for bit) and a textbook
reference. Every test runs with each kernel (the ``kernels`` fixture)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hcrmp_data.sim import geometry
from hcrmp_data.sim.geometry import visible_mask, visible_targets

pytestmark = pytest.mark.usefixtures("kernels")


def _kernel(eye: tuple[float, float], boxes: np.ndarray, n: int) -> list[bool]:
    return visible_mask(eye, boxes[:n], boxes, targets_lead_occluders=True).tolist()


def _rows(boxes: np.ndarray) -> list[tuple[float, ...]]:
    return [tuple(b) for b in boxes.tolist()]


def _segment_hits_box(px: float, py: float, qx: float, qy: float, box: tuple[float, ...]) -> tuple[bool, float]:
    """Liang-Barsky clip of the segment p->q against the box shrunk by 5 cm; also how far from a
    different answer the clip was (the smallest margin met), so that near-ties can be skipped."""
    cx, cy, h, hl, hw = box[:5]
    c, s = math.cos(h), math.sin(h)
    # endpoints in the box frame
    ax, ay = (px - cx) * c + (py - cy) * s, (py - cy) * c - (px - cx) * s
    bx, by = (qx - cx) * c + (qy - cy) * s, (qy - cy) * c - (qx - cx) * s
    lo, hi, margin = 0.0, 1.0, math.inf
    for p0, dp, half in ((ax, bx - ax, hl - 0.05), (ay, by - ay, hw - 0.05)):
        if abs(dp) < 1e-12:
            margin = min(margin, abs(half - abs(p0)))
            if abs(p0) > half:
                return False, margin
            continue
        t0, t1 = (-half - p0) / dp, (half - p0) / dp
        lo, hi = max(lo, min(t0, t1)), min(hi, max(t0, t1))
    length = math.hypot(qx - px, qy - py)
    margin = min(margin, abs(hi - lo) * length)
    return lo <= hi, margin


def _reference(eye: tuple[float, float], boxes: np.ndarray, n: int) -> tuple[list[bool], float]:
    """Visible when any of centre and corners has a sight line that no other box crosses."""
    out, margin = [], math.inf
    for t in range(n):
        cx, cy, h, hl, hw = boxes[t]
        c, s = math.cos(h), math.sin(h)
        points = [(cx, cy)] + [(cx + sx * hl * c - sy * hw * s, cy + sx * hl * s + sy * hw * c)
                               for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
        seen = False
        for qx, qy in points:
            blocked = False
            for j, box in enumerate(boxes):
                if j == t:
                    continue
                hit, m = _segment_hits_box(eye[0], eye[1], qx, qy, tuple(box))
                margin = min(margin, m)
                blocked = blocked or hit
            seen = seen or not blocked
        out.append(seen)
    return out, margin


def _scene(rng: np.random.Generator, m: int, aligned: bool) -> np.ndarray:
    boxes = np.column_stack([rng.uniform(-60, 60, m), rng.uniform(-8, 8, m), rng.uniform(-math.pi, math.pi, m),
                             rng.uniform(0.2, 5.0, m), rng.uniform(0.2, 1.5, m)])
    if aligned:
        boxes[:, 2] = 0.0
    return boxes


@pytest.mark.parametrize("aligned", [True, False])
def test_matches_numpy_kernel_and_reference_on_random_scenes(aligned: bool) -> None:
    rng = np.random.default_rng(7 if aligned else 8)
    compared, hidden = 0, 0
    for _ in range(300):
        m = int(rng.integers(1, 22))
        n = int(rng.integers(1, m + 1))
        boxes = _scene(rng, m, aligned)
        eye = (float(rng.uniform(-2, 2)), float(rng.uniform(-2, 2)))
        expected = _kernel(eye, boxes, n)
        assert visible_targets(eye, _rows(boxes), n) == expected
        reference, margin = _reference(eye, boxes, n)
        if margin > 1e-6:  # a textbook test agrees wherever the geometry is not a near-tie
            assert reference == expected
            compared += 1
            hidden += n - sum(expected)
    assert compared > 200 and hidden > 100


def test_road_like_scenes_with_parked_rows() -> None:
    """Rows of parked cars and lanes of traffic, all at heading 0, seen from a lane: the env's case."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        parked = np.column_stack([np.cumsum(rng.uniform(5.5, 12.0, 12)) - 30.0, np.full(12, -1.2),
                                  np.zeros(12), np.full(12, 2.25), np.full(12, 0.9)])
        traffic = np.column_stack([rng.uniform(-40, 80, 8), rng.choice([1.6, 4.8], 8), np.zeros(8),
                                   rng.choice([2.25, 5.0], 8), rng.choice([0.9, 1.2], 8)])
        ped = np.array([[rng.uniform(0, 60), rng.uniform(-3, 2), math.pi / 2, 0.25, 0.25]])
        boxes = np.vstack([parked, traffic, ped])
        eye = (float(rng.uniform(-5, 5)), float(rng.uniform(0.8, 5.5)))
        boxes = boxes[np.argsort(np.hypot(boxes[:, 0] - eye[0], boxes[:, 1] - eye[1]), kind="stable")]
        n = int(rng.integers(1, len(boxes) + 1))
        expected = _kernel(eye, boxes, n)
        rows = _rows(boxes)
        assert visible_targets(eye, rows, n) == expected
        for k in (1, 3, 10):  # stopping early gives a prefix holding k visible targets (or all of them)
            early = visible_targets(eye, rows, n, enough=k)
            assert early == expected[: len(early)]
            assert sum(early) == k or early == expected
            assert early + visible_targets(eye, rows, n, start=len(early)) == expected


EDGE_CASES = {
    # eye at the origin; rows are (cx, cy, heading, half_length, half_width)
    "behind a wall": [(20, 0, 0, 0.25, 0.25), (10, 0, 0, 2.0, 1.5)],
    "tangent to the shrunk edge": [(20, 1.0, 0, 0.5, 0.05), (10, 1.95, 0, 2.0, 2.0)],
    "sight line along an edge": [(20, 1.95, 0, 0.5, 0.0), (10, 0.0, 0, 2.0, 2.0)],
    "collinear queue": [(10, 0, 0, 2.25, 0.9), (20, 0, 0, 2.25, 0.9), (30, 0, 0, 2.25, 0.9)],
    "target centred on the eye": [(0, 0, 0, 2.25, 0.9), (10, 0, 0, 2.25, 0.9)],
    "zero-size target": [(15, 0, 0, 0.0, 0.0), (8, 0, 0, 1.0, 1.0), (15, 3, 0, 0.0, 0.0)],
    "target inside an occluder": [(10, 0, 0, 0.5, 0.5), (10, 0, 0, 3.0, 3.0)],
    "eye inside an occluder": [(10, 0, 0, 1.0, 1.0), (0.5, 0, 0, 2.25, 0.9)],
    "duplicate boxes": [(10, 0, 0, 2.25, 0.9), (10, 0, 0, 2.25, 0.9), (20, 0, 0, 2.25, 0.9)],
    "occluders thinner than the shrink": [(20, 0, 0, 0.5, 0.5), (10, 0, 0, 0.04, 3.0), (12, 0, 0.3, 3.0, 0.03)],
    "behind the eye across +-pi": [(-20, 0.1, 0, 1, 1), (-10, -0.1, 0, 2, 2), (-20, -0.1, math.pi, 1, 1)],
    "rotated occluders": [(20, 0, 0.7, 2.25, 0.9), (10, 1, math.pi / 2, 2.25, 0.9), (12, -2, -2.0, 3, 0.5)],
    "beside the eye": [(0.5, 3.0, 0, 2.25, 0.9), (0.0, 6.0, 0, 2.25, 0.9), (30, 9, 0, 2.25, 0.9)],
}


@pytest.mark.parametrize("name", sorted(EDGE_CASES))
def test_edge_cases_match_numpy_kernel(name: str) -> None:
    boxes = np.array(EDGE_CASES[name], dtype=np.float64)
    for eye in ((0.0, 0.0), (0.0, 0.5), (-1.0, -0.3)):
        for n in range(1, len(boxes) + 1):
            assert visible_targets(eye, _rows(boxes), n) == _kernel(eye, boxes, n), (name, eye, n)


def test_near_ties_are_left_to_the_numpy_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    real = geometry._visible_mask_rows
    monkeypatch.setattr(geometry, "_visible_mask_rows", lambda *a: calls.append(a) or real(*a))
    # a point target whose sight line touches the occluder's shrunk corner (9, 1): a margin of zero
    boxes = np.array([[18.0, 2.0, 0.0, 0.0, 0.0], [10.0, 0.0, 0.0, 1.05, 1.05]])
    eye = (0.0, 0.0)
    assert visible_targets(eye, _rows(boxes), 1) == _kernel(eye, boxes, 1)
    assert calls, "a zero margin must be decided by visible_mask"


def test_no_targets() -> None:
    assert visible_targets((0.0, 0.0), [(1.0, 1.0, 0.0, 1.0, 1.0)], 0) == []


def test_env_visibility_is_the_numpy_kernels(make) -> None:  # noqa: ANN001
    """The env decides only the K nearest visible candidates per step and the rest when asked for; both
    together are what visible_mask says about the 2K nearest agents against every nearer box."""
    from hcrmp_data.sim.observation import SENSOR_RANGE
    from hcrmp_data.sim.scripted import ScriptedDriver

    env = make("occluded_pedestrian", "high", max_agents=4)
    driver = ScriptedDriver(max_agents=4)
    obs, _ = env.reset(seed=11)
    deferred = 0
    for _ in range(120):
        obs, _, terminated, truncated, _ = env.step(driver(obs))
        frame = env._last_frame
        deferred += frame["sight_lines"] is not None
        ego = env.ego
        eye = (ego.x + 0.75 * math.cos(ego.heading), ego.y + 0.75 * math.sin(ego.heading))
        rows = frame["rows"]
        in_range = sorted((math.hypot(r[0] - eye[0], r[1] - eye[1]), i) for i, r in enumerate(rows))
        in_range = [(d, i) for d, i in in_range if d <= SENSOR_RANGE]
        candidates = in_range[:8]
        if candidates:
            reach = candidates[-1][0]
            occluders = [i for _, i in candidates] + [i for d, i in in_range[8:] if d - rows[i][3] <= reach]
            boxes = np.array([rows[i][:5] for i in occluders])
            seen = _kernel(eye, boxes, len(candidates))
            assert frame["visible_rows"] == [i for (_, i), v in zip(candidates, seen, strict=True) if v]
        if terminated or truncated:
            break
    assert deferred > 10, "the test should cover steps whose farther candidates were left for later"
