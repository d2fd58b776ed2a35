"""``bench learn``'s pieces without SUMO: the trivial reference policies, cell parsing, config, floors, curves.

The end-to-end run (SUMO, training, evaluation) is tests/cli/test_bench_learn_cli.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hcrmp_data.errors import ConfigError
from hcrmp_data.rl.bench import ALL_CELLS, LearnBenchConfig, parse_cells, parse_seeds, train_base
from hcrmp_data.rl.bench_report import curves_png, evaluate_floors, markdown
from hcrmp_data.sim import kinematics
from hcrmp_data.sim.reference_policies import REFERENCE_POLICIES, ReferenceTask, make_reference_policy


def test_zero_and_brake_are_constant_actions_whatever_the_observation() -> None:
    rng = np.random.default_rng(0)
    zero, brake = make_reference_policy("zero"), make_reference_policy("brake")
    for _ in range(5):
        obs = rng.uniform(-1, 1, size=120).astype(np.float32)
        zero.reset()
        assert np.array_equal(zero(obs), np.array([0.0, 0.0], np.float32))
        assert np.array_equal(brake(obs), np.array([-1.0, 0.0], np.float32))
    a = zero(obs)
    a[0] = 1.0  # a caller's edit never changes the next action
    assert zero(obs)[0] == 0.0


def test_zero_keeps_the_reset_speed_and_brake_stops_and_stands() -> None:
    limits = kinematics.VehicleLimits()
    start = kinematics.EgoState(0.0, 0.0, 0.0, 12.0)
    zero, brake = make_reference_policy("zero"), make_reference_policy("brake")
    s = start
    for _ in range(50):
        s = kinematics.step(s, *zero(np.zeros(3)).tolist(), 0.1, limits)
    assert s.speed == pytest.approx(12.0) and s.heading == pytest.approx(0.0) and s.y == pytest.approx(0.0)
    assert s.x == pytest.approx(12.0 * 5.0)
    s = start
    for _ in range(50):  # 12 m/s at 8 m/s^2: stopped after 1.5 s, then stands
        s = kinematics.step(s, *brake(np.zeros(3)).tolist(), 0.1, limits)
    assert s.speed == 0.0 and s.x == pytest.approx(12.0**2 / (2 * limits.max_brake), abs=0.7)
    assert kinematics.step(s, -1.0, 0.0, 0.1, limits).x == s.x


def test_unknown_reference_policy_names_the_choices() -> None:
    with pytest.raises(ConfigError, match="scripted, zero, brake"):
        make_reference_policy("random")
    with pytest.raises(ConfigError, match="reference policy"):
        ReferenceTask("merging", "low", "idle", ((1, "low"),), ".")
    assert REFERENCE_POLICIES == ("scripted", "zero", "brake")


def test_cells_parse_lists_repeats_and_all() -> None:
    assert parse_cells(["overtaking/low,merging/low"]) == (("overtaking", "low"), ("merging", "low"))
    assert parse_cells(["merging/low", "merging/low", "trilemma/all"]) == (
        ("merging", "low"), ("trilemma", "low"), ("trilemma", "medium"), ("trilemma", "high"))
    assert parse_cells(["all"]) == ALL_CELLS and len(ALL_CELLS) == 12
    assert parse_cells(["all/high"]) == tuple((s, "high") for s, _ in ALL_CELLS[::3])
    for bad, message in (("merging", "SCENARIO/DENSITY"), ("highway/low", "unknown scenario"),
                         ("merging/mixed", "unknown density"), ("", "at least one")):
        with pytest.raises(ConfigError, match=message):
            parse_cells([bad])
    assert parse_seeds(["0,1", "2"]) == (0, 1, 2)
    with pytest.raises(ConfigError, match="--seeds"):
        parse_seeds(["a"])


def test_train_base_preseeds_the_cache_and_guards_per_run_keys() -> None:
    base = train_base()
    assert base.scm == {"preseed": True} and base.ppo == {}
    tiny = train_base(["ppo.n_envs=2", "ppo.network.frames=2"])
    assert tiny.ppo == {"n_envs": 2, "network": {"frames": 2}}
    with pytest.raises(ConfigError, match="--steps"):
        train_base(["steps=5"])
    with pytest.raises(ConfigError, match="unknown key"):
        train_base(["ppoo.n_envs=2"])
    cfg = LearnBenchConfig(cells=(("merging", "low"),), steps=512, train=tiny)
    run = cfg.run_config("hcrmp", ("merging", "low"), 3)
    assert (run.method, run.scenario, run.density, run.steps, run.seed) == ("hcrmp", "merging", "low", 512, 3)
    assert run.scm == {"preseed": True} and run.ppo == tiny.ppo
    with pytest.raises(ConfigError, match="unknown method"):
        LearnBenchConfig(methods=("dqn",))
    with pytest.raises(ConfigError, match="--hint-rounds"):
        LearnBenchConfig(hint_rounds=0)
    rounds = LearnBenchConfig(hint_rounds=3)
    assert (rounds.rounds("hcrmp"), rounds.rounds("hcrmp-no-asr"), rounds.rounds("ppo"), rounds.rounds("mc-ppo")) \
        == (3, 3, 1, 1)


def _row(method: str, cell: str, sr: float, cr: float = 0.0) -> dict:
    scenario, density = cell.split("/")
    kind = "reference" if method in REFERENCE_POLICIES else "learned"
    return {"method": method, "kind": kind, "scenario": scenario, "density": density, "SR": sr, "CR": cr,
            "seeds": [0] if kind == "learned" else [], "episodes": 10, "env_steps": 0, "wall_s": 0.0}


def test_floors_known_answers_and_only_for_present_cells() -> None:
    rows = [_row("ppo", "merging/low", 60.0), _row("hcrmp", "merging/low", 45.0),
            _row("scripted", "merging/low", 90.0), _row("zero", "merging/low", 10.0),
            _row("brake", "merging/low", 25.0),
            _row("ppo", "trilemma/high", 80.0), _row("hcrmp", "trilemma/high", 80.0, cr=50.0),
            _row("scripted", "trilemma/high", 70.0), _row("zero", "trilemma/high", 0.0),
            _row("brake", "trilemma/high", 0.0)]
    floors = evaluate_floors(rows)
    got = {(f["floor"], f["method"], f["scenario"], f["density"]): (f["pass"], f["threshold"]) for f in floors}
    assert got == {
        ("ppo-sr", "ppo", "merging", "low"): (True, 60.0),  # overtaking/low is absent: no floor for it
        ("beats-trivial", "ppo", "merging", "low"): (True, 45.0),  # max(10, 25) + 20
        ("beats-trivial", "hcrmp", "merging", "low"): (True, 45.0),
        ("beats-trivial", "ppo", "trilemma", "high"): (True, 20.0),
        ("beats-trivial", "hcrmp", "trilemma", "high"): (True, 20.0),
        ("hcrmp-safe", "hcrmp", "trilemma", "high"): (False, 50.0),  # CR < 50 is strict
    }
    trivial = next(f for f in floors if f["floor"] == "beats-trivial")
    assert (trivial["zero_SR"], trivial["brake_SR"]) == (10.0, 25.0)
    assert evaluate_floors([_row("hcrmp", "merging/low", math.nan)]) == []  # no references, no ppo: nothing applies
    doc = {"rows": rows, "floors": floors, "wall_s": 1.0,
           "config": {"steps": 512, "seeds": [0], "episodes": 10, "eval": {"confidence": 0.95}}}
    text = markdown(doc)
    assert "| trilemma | high | hcrmp |" in text and "FAIL" in text and "5 of 6 floors pass" in text


def test_curves_png_draws_every_cell() -> None:
    rows = [{"update": u, "env_steps": 512 * u, "mean_return": -5.0 + u, "share_success": u / 4} for u in range(1, 4)]
    curves = {cell: [("ppo", 0, rows), ("hcrmp", 0, rows), ("hcrmp", 1, [])] for cell in ALL_CELLS[:4]}
    png = curves_png(curves, dpi=30)  # 4 cells: a 2 x 3 grid with two empty axes
    assert png.startswith(b"\x89PNG\r\n\x1a\n")
