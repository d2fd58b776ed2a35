"""The C kernels (``_native.c``) against their plain-Python twins, bit for bit: same floats, same order,
same errors. Floats are compared by their bytes, so that -0.0 against 0.0 or one ulp counts."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from hcrmp_data.sim import native, observation
from hcrmp_data.sim.agents import KERNEL_CONSTANTS, agents_view, agents_view_py
from hcrmp_data.sim.geometry import road_geometry
from hcrmp_data.sim.networks import net_path
from hcrmp_data.sim.scenarios import SCENARIOS

C = native.c
pytestmark = pytest.mark.skipif(C is None, reason="the C kernels are not built (the kernels fixture fails for this)")


def _bits(value: object) -> object:
    """Floats anywhere in nested tuples/lists as their IEEE bytes."""
    if isinstance(value, float):
        return struct.pack("<d", value)
    if isinstance(value, (list, tuple)):
        return type(value)(_bits(v) for v in value)
    return value


def _rows(rng: np.random.Generator, n: int) -> list[tuple]:
    kinds = rng.choice([observation.KIND_VEHICLE, observation.KIND_PEDESTRIAN, observation.KIND_STATIC], n)
    return [(float(rng.uniform(-80, 80)), float(rng.uniform(-12, 12)), float(rng.uniform(-math.pi, math.pi)),
             float(rng.uniform(0.2, 6.0)), float(rng.uniform(0.2, 1.5)), float(rng.normal(0, 15)),
             float(rng.normal(0, 2)), int(k)) for k in kinds]


def _view_args(rng: np.random.Generator) -> tuple:
    rows = _rows(rng, int(rng.integers(0, 40)))
    if rows and rng.random() < 0.25:  # equal distances: ties go by row, as Python's tuple sort
        rows += [rows[0]] * 3
    if rows and rng.random() < 0.3:  # an agent just right of the lane centre: round() gives 0, never -0.0
        rows[0] = (rows[0][0], -0.4, *rows[0][2:])
    ego = (float(rng.uniform(-3, 3)), float(rng.uniform(-2, 2)), float(rng.normal(0, 0.2)), float(rng.uniform(0, 30)),
           float(rng.normal(0, 0.05)), float(rng.uniform(-1.7, 1.7)))
    eye = (ego[0] + 0.75 * math.cos(ego[2]), ego[1] + 0.75 * math.sin(ego[2]))
    ego_box = (ego[0], ego[1], ego[2], 2.25, 0.9)
    max_agents = int(rng.integers(1, 12))
    return rows, eye, ego_box, ego, 2 * max_agents, max_agents


def test_agents_view_matches_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    hits = zero_lanes = 0
    for _ in range(600):
        args = _view_args(rng)
        got = agents_view(*args)
        want = agents_view_py(*args)
        assert _bits(got) == _bits(want)
        hits += len(got[0])
        zero_lanes += sum(1 for k in range(5, len(got[5]), 9) if got[5][k] == 0.0)
    assert hits > 20 and zero_lanes > 100  # contacts and centred agents were exercised


def test_agents_view_leaves_near_ties_to_the_python_path(monkeypatch: pytest.MonkeyPatch) -> None:
    # a point target whose sight line touches the occluder's shrunk corner: the C kernel declines to decide
    rows = [(18.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0), (10.0, 0.0, 0.0, 1.05, 1.05, 0.0, 0.0, 0)]
    args = (rows, (0.0, 0.0), (-30.0, 0.0, 0.0, 2.25, 0.9), (-30.75, 0.0, 0.0, 10.0, 0.0, 0.0), 4, 2)
    assert C.agents_view(rows, 0.0, 0.0, *args[2:], math.hypot, KERNEL_CONSTANTS) is None
    assert _bits(agents_view(*args)) == _bits(agents_view_py(*args))


def test_agents_view_refuses_what_round_refuses() -> None:
    rng = np.random.default_rng(4)
    rows, eye, ego_box, ego, n, k = _view_args(rng)
    rows = [(eye[0] + 5.0, 0.0, 0.0, 2.25, 0.9, 0.0, 0.0, 0)]
    nan_lane = (*ego[:5], math.nan)  # a visible agent whose lateral offset in lanes is NaN
    for view in (agents_view, agents_view_py):
        with pytest.raises(ValueError):
            view(rows, eye, ego_box, nan_lane, n, k)
    rows = [(eye[0] + 5.0, 0.0, 0.0, 2.25, 0.9, 0.0, 0.0, 0), (1.0, 2.0)]
    with pytest.raises(ValueError, match="8 values"):
        agents_view(rows, eye, ego_box, ego, n, k)
    with pytest.raises(TypeError):
        agents_view([("a",) * 8], eye, ego_box, ego, n, k)
    with pytest.raises(ValueError, match="max_agents"):
        C.agents_view(rows[:1], *eye, ego_box, ego, n, 0, math.hypot, KERNEL_CONSTANTS)


@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")  # 1e300 to float32: inf
@pytest.mark.parametrize("max_agents", [1, 4, 10])
def test_vector_matches_bit_for_bit(max_agents: int) -> None:
    rng = np.random.default_rng(max_agents)
    special = [math.nan, math.inf, -math.inf, -0.0, 1e300, -1e-300, 5.0, -5.0]
    for _ in range(300):
        parts = [tuple(float(v) for v in rng.normal(0, 20, size)) for size in (6, 6, 2)]
        agents = [float(v) for v in rng.normal(0, 60, 9 * int(rng.integers(0, max_agents + 2)))]
        if rng.random() < 0.3:
            k = int(rng.integers(0, 6))
            parts[0] = parts[0][:k] + (special[int(rng.integers(len(special)))],) + parts[0][k + 1:]
            if agents:
                agents[int(rng.integers(len(agents)))] = special[int(rng.integers(len(special)))]
        got = observation.vector(*parts, agents, max_agents)
        want = observation.vector_py(*parts, agents, max_agents)
        assert got.dtype == want.dtype == np.float32 and got.shape == want.shape
        assert got.tobytes() == want.tobytes()


def test_vector_rejects_wrong_buffers() -> None:
    out = np.empty(4, dtype=np.float64)
    with pytest.raises(ValueError, match="float32"):
        C.fill_vector(out, np.ones(4, dtype=np.float32), (1.0,), (1.0,), [], 5.0)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_nearest_segment_matches(scenario: str) -> None:
    geometry = road_geometry(str(net_path(scenario)))
    rng = np.random.default_rng(2)
    xs = rng.uniform(-50, 1200, 2000)
    ys = rng.uniform(-30, 30, 2000)
    for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
        got = C.nearest_segment(geometry._segment_array, x, y)
        assert _bits(got) == _bits(geometry.nearest_segment_py(x, y))


def test_agent_rows_match_bit_for_bit() -> None:
    from hcrmp_data.sim.sumo import DEFAULT_SIZE, EGO, OBSTACLE, SumoSession

    rng = np.random.default_rng(3)
    session = SumoSession.__new__(SumoSession)  # agent_rows_py reads only these three attributes
    for _ in range(100):
        results = {}
        for k in range(int(rng.integers(0, 30))):
            results[f"v{k}"] = {0x42: (float(rng.uniform(0, 900)), float(rng.uniform(-5, 12))),
                                0x43: float(rng.uniform(-180, 360)), 0x40: float(rng.uniform(0, 35))}
        results[EGO] = results.get("v0", {0x42: (0.0, 0.0), 0x43: 90.0, 0x40: 1.0})
        results[OBSTACLE] = {0x42: (500.0, 4.8), 0x43: 90.0, 0x40: 0.0}
        results["ego.shadow"] = {0x42: (1.0, 1.0), 0x43: 90.0, 0x40: 1.0}
        session._special_ids = {"ego.shadow"}
        session._sizes = {f"v{k}": (float(rng.uniform(3, 12)), 2.0) for k in range(0, 30, 2)}
        want = session.agent_rows_py(results)
        got = C.agent_rows(results, EGO, session._special_ids, session._sizes, DEFAULT_SIZE, 0x42, 0x43, 0x40,
                           OBSTACLE, observation.KIND_STATIC, observation.KIND_VEHICLE)
        assert _bits(got) == _bits(want)
        assert "ego.shadow" not in got[0] and EGO not in got[0] and OBSTACLE in got[0]


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_env_episodes_identical_with_either_kernels(scenario: str, make, monkeypatch) -> None:  # noqa: ANN001
    """Whole episodes under the scripted driver: every observation, reward and visible row the same."""
    from hcrmp_data.sim.scripted import ScriptedDriver

    def episode() -> list:
        env = make(scenario, "high")
        driver = ScriptedDriver()
        obs, _ = env.reset(seed=5)
        trace, done = [obs.tobytes()], False
        while not done:
            obs, reward, terminated, truncated, info = env.step(driver(obs))
            trace += [obs.tobytes(), struct.pack("<d", reward), sorted(info), env._last_frame["visible_rows"]]
            done = terminated or truncated
        env.close()
        return trace

    with_c = episode()
    monkeypatch.setattr(native, "c", None)
    assert episode() == with_c
    assert len(with_c) > 100


def test_kernels_env_var_selects_the_python_kernels() -> None:
    import os
    import subprocess
    import sys

    code = "from hcrmp_data.sim import native; print(native.kernels())"
    for value, expected in (("python", "python"), ("", "c")):
        env = {**os.environ, native.KERNELS_ENV: value}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        assert out.stdout.strip() == expected
