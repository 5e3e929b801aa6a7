"""Grader for exercise 7 (replay buffer and train/test split): compared with the reference's
ReplayBuffer on seeded random iterations, and checked for the properties of Algorithm 4
(every iteration kept, oldest dropped first) and of a proper split (sizes, disjoint, seeded,
shuffled)."""

import math

import numpy as np
import pytest

from course_lib.grading.checks import call_kept, put, scribble

S, A = 3, 2
NAMES = ("states", "actions", "next_states", "rewards", "costs")


def iteration(rng, T):
    """One iteration's transitions with distinct values (so any mix-up shows)."""
    s = rng.normal(size=(T, S))
    return s, rng.uniform(-1, 1, (T, A)), s + 0.1 * rng.normal(size=(T, S)), \
        rng.normal(size=T), (rng.random(T) < 0.3).astype(float)


def assert_holds(buffer, expected, what):
    got = buffer.arrays()
    assert len(got) == 5, "arrays() returns (states, actions, next_states, rewards, costs)"
    assert len(buffer) == len(expected[3]), f"{what}: len(buffer) = {len(buffer)}, expected " \
                                             f"{len(expected[3])}"
    for name, g, e in zip(NAMES, got, expected, strict=True):
        g = np.asarray(g)
        assert g.shape == e.shape, f"{what}: {name} has shape {g.shape}, expected {e.shape}"
        np.testing.assert_allclose(g, e, rtol=1e-6, atol=1e-6, err_msg=f"{what}: {name}")


def concat(parts):
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(5))


@pytest.mark.points(2)
def test_buffer_keeps_every_iteration(submission, reference):
    rng = np.random.default_rng(0)
    buffer = submission.ReplayBuffer(S, A, 1000)
    parts = []
    for k, T in enumerate((5, 7, 4)):
        parts.append(iteration(rng, T))
        buffer.add_iteration(*parts[-1])
        assert_holds(buffer, concat(parts), f"after iteration {k} (Algorithm 4 keeps them all)")


@pytest.mark.points(1)
def test_buffer_keeps_copies(submission, reference):
    """What the buffer holds is its own: a later change to the arrays the caller passed in,
    or to the arrays arrays() handed out, does not reach it."""
    rng = np.random.default_rng(3)
    buffer = submission.ReplayBuffer(S, A, 100)
    first, second = iteration(rng, 5), iteration(rng, 4)
    kept = put(submission, *first)                    # the caller's arrays, on its side
    buffer.add_iteration(*kept)
    for array in kept:
        scribble(array)                               # the caller reuses its arrays
    assert_holds(buffer, first, "after the caller changed the arrays it had added (keep "
                                "copies, not the caller's arrays)")
    buffer.add_iteration(*second)
    handed_out = call_kept(buffer.arrays)
    assert scribble(handed_out) == 5
    assert_holds(buffer, concat([first, second]), "after the caller changed the arrays "
                 "arrays() returned (hand out copies)")


@pytest.mark.points(2)
def test_buffer_capacity_drops_the_oldest(submission, reference):
    rng = np.random.default_rng(1)
    buffer = submission.ReplayBuffer(S, A, 10)
    first, second, big = iteration(rng, 6), iteration(rng, 6), iteration(rng, 15)
    buffer.add_iteration(*first)
    buffer.add_iteration(*second)
    both = concat([first, second])
    assert_holds(buffer, tuple(x[-10:] for x in both), "capacity 10 after 6 + 6 rows")
    buffer.add_iteration(*big)
    assert_holds(buffer, tuple(x[-10:] for x in big), "capacity 10 after an iteration of 15")
    exact = submission.ReplayBuffer(S, A, 10)
    parts = [iteration(rng, 4), iteration(rng, 6)]
    for part in parts:
        exact.add_iteration(*part)
    assert_holds(exact, concat(parts), "capacity 10 after 4 + 6 rows (exactly full: keep all)")
    one_more = iteration(rng, 1)
    exact.add_iteration(*one_more)
    assert_holds(exact, tuple(x[1:] for x in concat([*parts, one_more])),
                 "capacity 10 after 4 + 6 + 1 rows (the oldest row goes)")


@pytest.mark.points(1)
def test_buffer_matches_reference(submission, reference):
    rng = np.random.default_rng(2)
    mine, ref = submission.ReplayBuffer(S, A, 50), reference.ReplayBuffer(S, A, 50)
    for k in range(8):
        data = iteration(rng, int(rng.integers(1, 20)))
        mine.add_iteration(*data)
        ref.add_iteration(*data)
        assert_holds(mine, tuple(np.asarray(x, np.float64) for x in ref.arrays()),
                     f"after iteration {k}")


@pytest.mark.points(2)
def test_split_sizes_and_disjoint(submission, reference):
    for n in (10, 37, 100, 1001):
        for fraction in (0.2, 0.25, 0.5):
            train, test = (np.asarray(v) for v in submission.split_indices(n, fraction, 0))
            n_test = math.ceil(n * fraction)
            ref_train, ref_test = reference.split_indices(n, fraction, 0)
            assert len(test) == n_test == len(ref_test), (
                f"n={n}, test_fraction={fraction}: {len(test)} test rows, expected {n_test}")
            assert len(train) == n - n_test, f"n={n}: {len(train)} train rows, expected {n - n_test}"
            assert np.issubdtype(train.dtype, np.integer) and np.issubdtype(test.dtype, np.integer)
            assert not np.intersect1d(train, test).size, "a row is in both the train and test part"
            assert np.array_equal(np.union1d(train, test), np.arange(n)), \
                "every index 0 .. n-1 must be in one part"
            assert (np.diff(train) > 0).all() and (np.diff(test) > 0).all(), "sort both parts"


@pytest.mark.points(1)
def test_split_is_seeded(submission, reference):
    a, b, c = (submission.split_indices(500, 0.2, seed) for seed in (3, 3, 4))
    assert np.array_equal(a[1], b[1]) and np.array_equal(a[0], b[0]), \
        "same seed, different splits: draw from np.random.default_rng(seed)"
    assert not np.array_equal(a[1], c[1]), "different seeds gave the same split"


@pytest.mark.points(1)
def test_split_is_shuffled(submission, reference):
    n = 1000
    _, test = submission.split_indices(n, 0.2, 5)
    test = np.asarray(test)
    per_tenth = np.bincount(test // (n // 10), minlength=10)
    assert (per_tenth >= 5).all(), (
        f"test rows per tenth of the data {per_tenth.tolist()}: a random split draws test "
        "rows from everywhere, not one block")
