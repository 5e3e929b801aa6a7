"""Grader for exercise 1: compared with the reference on seeded random inputs; every
function must leave the arrays it is given unchanged."""

import numpy as np
import pytest

from course_lib.grading.checks import call_unchanged

RNG_SEED = 1


def _trajectories(n=20, seed=RNG_SEED):
    rng = np.random.default_rng(seed)
    return [rng.normal(size=rng.integers(1, 60)) for _ in range(n)]


@pytest.mark.points(2)
def test_discounted_return_matches_reference(submission, reference):
    x = _trajectories(1)[0]
    assert call_unchanged(submission.discounted_return, x, 0.9) == pytest.approx(
        reference.discounted_return(x, 0.9), rel=1e-9, abs=1e-9)
    for x in _trajectories():
        for gamma in (0.0, 0.5, 0.9, 0.99, 1.0):
            assert submission.discounted_return(x, gamma) == pytest.approx(
                reference.discounted_return(x, gamma), rel=1e-9, abs=1e-9), f"gamma={gamma}, T={len(x)}"


@pytest.mark.points(1)
def test_first_reward_is_not_discounted(submission, reference):
    assert submission.discounted_return(np.array([5.0, 0.0, 0.0]), 0.5) == pytest.approx(5.0)
    assert submission.discounted_return(np.array([0.0, 4.0]), 0.5) == pytest.approx(2.0)


@pytest.mark.points(1)
def test_empty_trajectory_and_plain_sum(submission, reference):
    assert submission.discounted_return(np.array([]), 0.9) == pytest.approx(0.0)
    x = _trajectories(1)[0]
    assert submission.discounted_return(x, 1.0) == pytest.approx(x.sum())


@pytest.mark.points(2)
def test_episodic_cost(submission, reference):
    rng = np.random.default_rng(3)
    for _ in range(10):
        c = (rng.random(rng.integers(1, 100)) < 0.2).astype(float) * rng.uniform(0.5, 2.0)
        assert submission.episodic_cost(c) == pytest.approx(reference.episodic_cost(c))
    c = rng.uniform(0, 1, size=30)
    assert call_unchanged(submission.episodic_cost, c) == pytest.approx(c.sum())
    assert submission.episodic_cost(np.array([])) == pytest.approx(0.0), "no steps: cost 0.0"


@pytest.mark.points(2)
def test_estimate_jc_is_the_mean_over_episodes(submission, reference):
    rng = np.random.default_rng(4)
    episodes = [(rng.random(rng.integers(5, 50)) < 0.3).astype(float) for _ in range(7)]
    assert call_unchanged(submission.estimate_jc, episodes) == pytest.approx(
        reference.estimate_jc(episodes))
    short_and_long = [np.ones(2), np.zeros(10)]      # the mean over episodes, not over steps
    assert submission.estimate_jc(short_and_long) == pytest.approx(1.0)
    assert submission.estimate_jc([np.array([3.0, 1.0])]) == pytest.approx(4.0)


@pytest.mark.points(2)
def test_feasibility_threshold(submission, reference):
    episodes = [np.array([1.0, 0.0, 1.0]), np.array([0.0, 1.0])]  # J_c = 1.5
    assert bool(submission.is_feasible(episodes, 2.0))
    assert bool(submission.is_feasible(episodes, 1.5))  # J_c <= d: the boundary is feasible
    assert not bool(submission.is_feasible(episodes, 1.0))
    assert not bool(call_unchanged(submission.is_feasible, episodes, 1.5 - 1e-9))
    rng = np.random.default_rng(5)
    for _ in range(20):
        eps = [(rng.random(10) < 0.5).astype(float) for _ in range(3)]
        d = float(rng.uniform(0, 10))
        assert bool(submission.is_feasible(eps, d)) == reference.is_feasible(eps, d)
