"""Grader for exercise 5 (delta-state targets and standardisation): compared with the
reference's standardisation and target layout on seeded random transitions, and checked for the
properties that matter: training statistics only, a zero-variance guard, eq. 5 inverted."""

import numpy as np
import pytest

from course_lib.grading.checks import call_unchanged

S, A, N = 4, 2, 60


def transitions(seed, n=N):
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(n, S)) * [1.0, 5.0, 0.1, 2.0] + [0.0, 3.0, -1.0, 0.5]
    actions = rng.uniform(-1, 1, size=(n, A))
    next_states = states + 0.1 * rng.normal(size=(n, S)) + 0.05 * actions @ rng.normal(size=(A, S))
    rewards = rng.normal(size=n)
    costs = (rng.random(n) < 0.3).astype(float)
    return states, actions, next_states, rewards, costs


def split(n, seed):
    perm = np.random.default_rng(seed).permutation(n)
    return np.sort(perm[: int(0.8 * n)]), np.sort(perm[int(0.8 * n):])


@pytest.mark.points(3)
def test_inputs_and_delta_targets(submission, reference):
    for seed in range(3):
        data = transitions(seed)
        x, y = call_unchanged(submission.make_inputs_targets, *data)
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == (N, S + A), f"x: shape {x.shape}, expected {(N, S + A)} = [N, S + A]"
        assert y.shape == (N, S + 2), f"y: shape {y.shape}, expected {(N, S + 2)} = [N, S + 2]"
        ref_x, ref_y = reference.make_inputs_targets(*data)
        np.testing.assert_allclose(x, ref_x, err_msg="inputs x = (s, a)")
        np.testing.assert_allclose(y[:, :S], data[2] - data[0], atol=1e-12,
                                   err_msg="the first S target columns are s' - s (eq. 5)")
        np.testing.assert_allclose(y, ref_y, atol=1e-12, err_msg="targets y = (s' - s, r, c)")


@pytest.mark.points(2)
def test_fit_standardizer_with_constant_columns(submission, reference):
    rng = np.random.default_rng(4)
    data = rng.normal(size=(40, 5)) * [1.0, 3.0, 1.0, 1.0, 0.2] + [0.0, 1.0, 0.0, 0.0, 7.0]
    data[:, 2] = 3.5                                  # a constant column
    data[:, 3] = 1.0 + 1e-9 * rng.normal(size=40)    # constant up to rounding
    mean, std = (np.asarray(v) for v in call_unchanged(submission.fit_standardizer, data))
    assert mean.shape == (5,) and std.shape == (5,), "expected [D] each"
    near = np.stack([np.tile([-1.0, 1.0], 20) * s for s in (0.5e-6, 2e-6, 1e-3)], axis=1)
    _, near_std = (np.asarray(v) for v in submission.fit_standardizer(near + 4.0))
    np.testing.assert_allclose(near_std, [1.0, 2e-6, 1e-3], rtol=1e-4, err_msg=(
        "columns with std 5e-7, 2e-6 and 1e-3 either side of MIN_STD = 1e-6: below it the "
        "std is replaced by 1.0, above it the std is kept"))
    ref_mean, ref_std = reference.fit_standardizer(data)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-5, atol=1e-6, err_msg="mean")
    np.testing.assert_allclose(std, ref_std, rtol=1e-5, atol=1e-6, err_msg=(
        "std: the population standard deviation (ddof=0), with 1.0 for constant columns"))
    z = (data - mean) / std
    assert np.isfinite(z).all(), "standardising a constant column gave inf or NaN"


@pytest.mark.points(2)
def test_statistics_come_from_the_training_rows(submission, reference):
    x, y = reference.make_inputs_targets(*transitions(5))
    train_idx, test_idx = split(N, 5)
    x[test_idx] += 10.0                              # test data unlike the training data
    y[test_idx] *= 3.0
    *_, stats = call_unchanged(submission.standardized_split, x, y, train_idx, test_idx)
    *_, ref_stats = reference.standardized_split(x, y, train_idx, test_idx)
    for key in ("x_mean", "x_std", "y_mean", "y_std"):
        assert key in stats, f"stats has no {key!r}"
        np.testing.assert_allclose(stats[key], ref_stats[key], rtol=1e-5, atol=1e-6, err_msg=(
            f"{key}: fit the statistics on the training rows only"))


@pytest.mark.points(1)
def test_standardized_arrays_match_reference(submission, reference):
    x, y = reference.make_inputs_targets(*transitions(6))
    train_idx, test_idx = split(N, 6)
    got = submission.standardized_split(x, y, train_idx, test_idx)
    ref = reference.standardized_split(x, y, train_idx, test_idx)
    for name, g, r in zip(("x_train", "y_train", "x_test", "y_test"), got[:4], ref[:4],
                          strict=True):
        assert np.shape(g) == np.shape(r), f"{name}: shape {np.shape(g)}, expected {np.shape(r)}"
        np.testing.assert_allclose(g, r, rtol=1e-5, atol=1e-5, err_msg=name)
    np.testing.assert_allclose(np.asarray(got[0]).mean(axis=0), 0.0, atol=1e-6,
                               err_msg="standardised training inputs have mean 0 per column")


@pytest.mark.points(1)
def test_predict_next_state_matches_reference(submission, reference):
    rng = np.random.default_rng(7)
    states = rng.normal(size=(30, S))
    z = rng.normal(size=(30, S + 2))
    y_mean, y_std = rng.normal(size=S + 2), rng.uniform(0.1, 2.0, size=S + 2)
    got = call_unchanged(submission.predict_next_state, states, z, y_mean, y_std)
    ref = reference.predict_next_state(states, z, y_mean, y_std)
    for name, g, r in zip(("next_states", "rewards", "costs"), got, ref, strict=True):
        assert np.shape(g) == np.shape(r), f"{name}: shape {np.shape(g)}, expected {np.shape(r)}"
        np.testing.assert_allclose(g, r, rtol=1e-9, atol=1e-9, err_msg=name)


@pytest.mark.points(1)
def test_round_trip_recovers_the_transition(submission, reference):
    states, actions, next_states, rewards, costs = transitions(8)
    y = np.concatenate([next_states - states, rewards[:, None], costs[:, None]], axis=1)
    y_mean, y_std = y.mean(axis=0), y.std(axis=0)
    z = (y - y_mean) / y_std                          # what a perfect network would output
    s1, r, c = submission.predict_next_state(states, z, y_mean, y_std)
    np.testing.assert_allclose(s1, next_states, atol=1e-9, err_msg=(
        "a perfect prediction of the standardised delta must give back s' (add s back)"))
    np.testing.assert_allclose(r, rewards, atol=1e-9, err_msg="rewards")
    np.testing.assert_allclose(c, costs, atol=1e-9, err_msg="costs")
