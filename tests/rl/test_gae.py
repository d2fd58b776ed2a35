"""GAE against hand computations: every expected number below is worked out in the comment above it."""

from __future__ import annotations

import numpy as np
import pytest

from hcrmp_data.rl.gae import gae

NAN = float("nan")


def col(*values: float) -> np.ndarray:
    """A [T, 1] column: one env."""
    return np.array(values, dtype=np.float64)[:, None]


def no_end(steps: int) -> np.ndarray:
    return np.zeros((steps, 1), dtype=bool)


def test_single_step_bootstraps_the_last_value() -> None:
    # delta = r + gamma * V(s_1) - V(s_0) = 1 + 0.9 * 2 - 0.5 = 2.3
    out = gae(col(1.0), col(0.5), no_end(1), no_end(1), col(NAN), np.array([2.0]), 0.9, 0.95)
    np.testing.assert_allclose(out.advantages, col(2.3))
    np.testing.assert_allclose(out.returns, col(2.8))


def test_single_terminal_step_has_no_bootstrap() -> None:
    # delta = 1 + 0 - 0.5 = 0.5, whatever the value after it
    out = gae(col(1.0), col(0.5), col(True), no_end(1), col(NAN), np.array([100.0]), 0.9, 0.95)
    np.testing.assert_allclose(out.advantages, col(0.5))


def test_multi_step() -> None:
    # gamma = 0.5, lambda = 0.5 (gamma * lambda = 0.25); r = (1, 2, 3), V = (1, 1, 1), V_last = 4
    # deltas: d2 = 3 + 0.5*4 - 1 = 4;  d1 = 2 + 0.5*1 - 1 = 1.5;  d0 = 1 + 0.5*1 - 1 = 0.5
    # A2 = 4;  A1 = 1.5 + 0.25*4 = 2.5;  A0 = 0.5 + 0.25*2.5 = 1.125
    out = gae(col(1, 2, 3), col(1, 1, 1), no_end(3), no_end(3), col(NAN, NAN, NAN), np.array([4.0]), 0.5, 0.5)
    np.testing.assert_allclose(out.advantages, col(1.125, 2.5, 4.0))
    np.testing.assert_allclose(out.returns, col(2.125, 3.5, 5.0))


def test_lambda_one_gives_monte_carlo_returns() -> None:
    # gamma = 0.5, lambda = 1, terminal at the end: G = (1 + 0.5*2 + 0.25*3, 2 + 0.5*3, 3) = (2.75, 3.5, 3)
    term = col(False, False, True).astype(bool)
    out = gae(col(1, 2, 3), col(0, 0, 0), term, no_end(3), col(NAN, NAN, NAN), np.array([9.0]), 0.5, 1.0)
    np.testing.assert_allclose(out.returns, col(2.75, 3.5, 3.0))


def test_termination_mid_rollout() -> None:
    # gamma = 0.5, lambda = 0.5; r = (1, 1, 1), V = (2, 2, 2), terminated at t=1, V_last = 10
    # d2 = 1 + 0.5*10 - 2 = 4 -> A2 = 4
    # d1 = 1 + 0 - 2 = -1 (terminal: no bootstrap, no carry) -> A1 = -1
    # d0 = 1 + 0.5*2 - 2 = 0 -> A0 = 0 + 0.25*(-1) = -0.25
    term = col(False, True, False).astype(bool)
    out = gae(col(1, 1, 1), col(2, 2, 2), term, no_end(3), col(NAN, NAN, NAN), np.array([10.0]), 0.5, 0.5)
    np.testing.assert_allclose(out.advantages, col(-0.25, -1.0, 4.0))


def test_truncation_mid_rollout_bootstraps_the_final_observation() -> None:
    # Same as above but truncated at t=1, real final obs valued 6 (the next row, V=2, is a new episode)
    # d2 = 4 -> A2 = 4
    # d1 = 1 + 0.5*6 - 2 = 2 (bootstrap from the final obs, no carry of A2) -> A1 = 2
    # d0 = 1 + 0.5*2 - 2 = 0 -> A0 = 0 + 0.25*2 = 0.5
    trunc = col(False, True, False).astype(bool)
    out = gae(col(1, 1, 1), col(2, 2, 2), no_end(3), trunc, col(NAN, 6.0, NAN), np.array([10.0]), 0.5, 0.5)
    np.testing.assert_allclose(out.advantages, col(0.5, 2.0, 4.0))


def test_terminated_wins_over_truncated() -> None:
    # both flags set: a terminal state, so the final value is not used: A = 1 - 2 = -1
    flag = col(True).astype(bool)
    out = gae(col(1.0), col(2.0), flag, flag, col(50.0), np.array([10.0]), 0.5, 0.5)
    np.testing.assert_allclose(out.advantages, col(-1.0))


def test_truncation_at_the_last_step_uses_final_value_not_last_value() -> None:
    # d = 1 + 0.5*6 - 2 = 2; last_values (10) belongs to the next episode
    flag = col(True).astype(bool)
    out = gae(col(1.0), col(2.0), no_end(1), flag, col(6.0), np.array([10.0]), 0.5, 0.5)
    np.testing.assert_allclose(out.advantages, col(2.0))


def test_two_critics_with_different_rewards_and_two_envs() -> None:
    # gamma = 0.5, lambda = 0.5, T = 2, N = 2 envs; env 1 terminates at t=0.
    # critic 0 (safety):     r = [[0, -10], [0, 0]],  V = 0 everywhere, V_last = (0, 0)
    #   env 0: A = (0, 0).  env 1: t=0 terminal: A0 = -10; t=1: A1 = 0
    # critic 1 (efficiency): r = [[1, 1], [1, 1]],    V = 1 everywhere, V_last = (1, 1)
    #   env 0: d1 = 1 + 0.5 - 1 = 0.5, d0 = 0.5 -> A1 = 0.5, A0 = 0.5 + 0.25*0.5 = 0.625
    #   env 1: t=1: d = 0.5 -> A1 = 0.5; t=0 terminal: d = 1 - 1 = 0 -> A0 = 0
    rewards = np.array([[[0, -10], [0, 0]], [[1, 1], [1, 1]]], dtype=float)
    values = np.array([np.zeros((2, 2)), np.ones((2, 2))])
    term = np.array([[False, True], [False, False]])
    out = gae(rewards, values, term, np.zeros((2, 2), bool), np.full((2, 2, 2), NAN),
              np.array([[0.0, 0.0], [1.0, 1.0]]), 0.5, 0.5)
    np.testing.assert_allclose(out.advantages[0], [[0.0, -10.0], [0.0, 0.0]])
    np.testing.assert_allclose(out.advantages[1], [[0.625, 0.0], [0.5, 0.5]])


def test_leading_critic_axis_equals_calling_per_critic() -> None:
    gen = np.random.default_rng(0)
    rewards, values, final = gen.normal(size=(3, 2, 7, 4))  # 2 critics, T=7, N=4
    term, trunc = gen.random((7, 4)) < 0.2, gen.random((7, 4)) < 0.2
    last = gen.normal(size=(2, 4))
    together = gae(rewards, values, term, trunc, final, last, 0.9, 0.8)
    for c in range(2):
        alone = gae(rewards[c], values[c], term, trunc, final[c], last[c], 0.9, 0.8)
        np.testing.assert_array_equal(together.advantages[c], alone.advantages)


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(ValueError, match="final_values must be finite"):
        gae(col(1.0), col(0.0), no_end(1), col(True).astype(bool), col(NAN), np.array([0.0]), 0.9, 0.9)
    with pytest.raises(ValueError, match="last_values"):
        gae(col(1.0), col(0.0), no_end(1), no_end(1), col(0.0), np.array([0.0, 1.0]), 0.9, 0.9)
    with pytest.raises(ValueError, match="gamma"):
        gae(col(1.0), col(0.0), no_end(1), no_end(1), col(0.0), np.array([0.0]), 1.5, 0.9)
