"""Reference CMDP returns (thesis 1.1): hand-computed values, batching and bad input."""

import math

import numpy as np
import pytest

from course_lib.cmdp.returns import (
    discounted_return,
    discounted_returns,
    episodic_cost,
    episodic_costs,
    is_feasible,
    rewards_to_go,
)


def test_discounted_return_by_hand():
    assert discounted_return([1.0, 1.0, 1.0], 0.5) == pytest.approx(1.75)
    assert discounted_return([2.0, -1.0, 4.0], 0.9) == pytest.approx(2.0 - 0.9 + 4.0 * 0.81)
    assert discounted_return([3.0, 5.0, 7.0], 0.0) == 3.0  # only r_0 counts
    assert discounted_return([3.0, 5.0, 7.0], 1.0) == 15.0
    assert discounted_return([], 0.9) == 0.0
    assert isinstance(discounted_return(np.arange(4), 0.9), float)


def test_long_trajectory_matches_geometric_series():
    gamma = 0.99
    assert discounted_return(np.ones(5000), gamma) == pytest.approx((1 - gamma**5000) / (1 - gamma))


def test_rewards_to_go_is_backward_recursion():
    g = rewards_to_go([1.0, 2.0, 3.0], 0.5)
    np.testing.assert_allclose(g, [1 + 0.5 * 2 + 0.25 * 3, 2 + 0.5 * 3, 3.0])
    rng = np.random.default_rng(0)
    r = rng.normal(size=50)
    assert rewards_to_go(r, 0.95)[0] == pytest.approx(discounted_return(r, 0.95))


def test_batched_forms_match_one_by_one():
    rng = np.random.default_rng(1)
    batch = rng.normal(size=(6, 20))
    np.testing.assert_allclose(discounted_returns(batch, 0.9),
                               [discounted_return(row, 0.9) for row in batch])
    ragged = [[1.0, 1.0], [1.0], [], [0.0, 0.0, 2.0]]
    np.testing.assert_allclose(discounted_returns(ragged, 0.5), [1.5, 1.0, 0.0, 0.5])
    np.testing.assert_allclose(episodic_costs(ragged), [2.0, 1.0, 0.0, 2.0])
    assert episodic_costs(batch).shape == (6,)


def test_episodic_cost_counts_hazard_steps_by_default():
    costs = [0, 1, 1, 0, 1]
    assert episodic_cost(costs) == 3.0
    assert episodic_cost(costs, gamma=0.5) == pytest.approx(0.5 + 0.25 + 0.0625)


def test_is_feasible_scalar_array_and_tolerance():
    assert is_feasible(0.2, 0.25) is True
    assert is_feasible(0.25, 0.25) is True  # J_c <= d, equality is feasible
    assert is_feasible(0.3, 0.25) is False
    assert is_feasible(0.25 + 1e-9, 0.25, atol=1e-8) is True
    np.testing.assert_array_equal(is_feasible(np.array([0.0, 1.0, 2.0]), 1), [True, True, False])
    assert is_feasible(math.inf, 10.0) is False


@pytest.mark.parametrize("gamma", [-0.1, 1.5, float("nan"), "0.9", True, None])
def test_bad_gamma_raises_naming_it(gamma):
    with pytest.raises(ValueError, match="gamma"):
        discounted_return([1.0], gamma)
    with pytest.raises(ValueError, match="gamma"):
        episodic_costs([[1.0]], gamma)


def test_bad_sequences_raise():
    with pytest.raises(ValueError, match="rewards"):
        discounted_return([[1.0, 2.0]], 0.9)  # 2-D belongs to the batched form
    with pytest.raises(ValueError, match="rewards"):
        discounted_return([1.0, float("nan")], 0.9)
    with pytest.raises(ValueError, match="costs"):
        episodic_cost(["a"])
    with pytest.raises(ValueError, match="rewards"):
        discounted_returns(np.zeros(3), 0.9)  # 1-D is one trajectory, not a batch
    with pytest.raises(ValueError, match=r"rewards\[1\]"):
        discounted_returns([[1.0], [np.inf]], 0.9)


@pytest.mark.parametrize("d", [float("inf"), float("nan"), "1", None, True])
def test_bad_threshold_raises_naming_d(d):
    with pytest.raises(ValueError, match="d:"):
        is_feasible(0.1, d)


def test_bad_jc_and_atol_raise():
    with pytest.raises(ValueError, match="j_c"):
        is_feasible(float("nan"), 1.0)
    with pytest.raises(ValueError, match="atol"):
        is_feasible(0.1, 1.0, atol=-1.0)
