"""Grader for exercise 3 (the CEM update): compared with the reference's CEM on seeded inputs,
and checked for the properties of Algorithm 2 (elites are the best, smoothing, bounds)."""

import numpy as np
import pytest

from course_lib.grading.checks import call_unchanged

LOW, HIGH = np.array([-1.0, -0.5]), np.array([1.0, 0.8])
H, K, N_ELITES = 5, 40, 6


def quadratic(target, weights=None):
    """score = -sum w (a - target)^2 over the whole sequence: best at ``target``."""
    target = np.asarray(target, dtype=np.float64)
    w = np.ones_like(target) if weights is None else np.asarray(weights, dtype=np.float64)

    def score_fn(sequences):
        return -np.sum(w * (sequences - target) ** 2, axis=(1, 2))
    return score_fn


def bumpy(seed):
    """A random smooth score with several local optima."""
    rng = np.random.default_rng(seed)
    freq, phase = rng.uniform(1, 4, size=(H, 2)), rng.uniform(0, 6, size=(H, 2))
    target = rng.uniform(LOW, HIGH, size=(H, 2))

    def score_fn(sequences):
        return (np.sum(np.cos(freq * sequences + phase), axis=(1, 2))
                - 2.0 * np.sum((sequences - target) ** 2, axis=(1, 2)))
    return score_fn


class Recorder:
    def __init__(self, fn):
        self.fn, self.calls = fn, []

    def __call__(self, sequences):
        self.calls.append(np.array(sequences, copy=True))
        return self.fn(sequences)


def decide(module, score_fn, seed, n_iterations=4, alpha=0.1, init_std=0.5, n_samples=K,
           n_elites=N_ELITES):
    return module.cem_decision(score_fn, np.random.default_rng(seed), LOW, HIGH, H, n_samples,
                               n_elites, n_iterations, alpha, init_std)


@pytest.mark.points(2)
def test_select_elites_matches_reference(submission, reference):
    rng = np.random.default_rng(0)
    for n_elites in (1, 5, 12, 30):
        seqs, scores = rng.normal(size=(30, 4, 2)), rng.normal(size=30)
        got = np.asarray(call_unchanged(submission.select_elites, seqs, scores, n_elites))
        assert got.shape == (n_elites, 4, 2), f"shape {got.shape}, expected ({n_elites}, 4, 2)"
        np.testing.assert_allclose(got, reference.select_elites(seqs, scores, n_elites),
                                   err_msg="elites (best first)")


@pytest.mark.points(1)
def test_elites_are_the_best(submission, reference):
    rng = np.random.default_rng(1)
    seqs = np.arange(50, dtype=float)[:, None, None] * np.ones((50, 3, 2))  # row id as value
    scores = rng.normal(size=50)
    ids = np.asarray(submission.select_elites(seqs, scores, 8))[:, 0, 0].astype(int)
    others = np.setdiff1d(np.arange(50), ids)
    assert scores[ids].min() >= scores[others].max(), (
        f"an elite scores {scores[ids].min():.3f} but a discarded sequence scores "
        f"{scores[others].max():.3f}: the elites are the highest scores")
    assert ids[0] == int(np.argmax(scores)), "the first elite should be the best sequence"


@pytest.mark.points(2)
def test_refit_matches_reference(submission, reference):
    rng = np.random.default_rng(2)
    for alpha in (0.0, 0.1, 0.5, 0.9):
        mean, var = rng.normal(size=(H, 2)), rng.uniform(0.1, 1.0, size=(H, 2))
        elites = rng.normal(loc=1.0, scale=0.3, size=(N_ELITES, H, 2))
        got_m, got_v = call_unchanged(submission.refit, mean, var, elites, alpha)
        ref_m, ref_v = reference.refit(mean, var, elites, alpha)
        assert np.shape(got_m) == (H, 2) and np.shape(got_v) == (H, 2), "expected [H, A] each"
        np.testing.assert_allclose(got_m, ref_m, rtol=1e-5, atol=1e-6, err_msg=f"mean, alpha={alpha}")
        np.testing.assert_allclose(got_v, ref_v, rtol=1e-5, atol=1e-6, err_msg=f"var, alpha={alpha}")


@pytest.mark.points(1)
def test_refit_without_smoothing_is_the_elite_statistics(submission, reference):
    rng = np.random.default_rng(3)
    mean, var = np.zeros((H, 2)), np.ones((H, 2))
    elites = rng.normal(loc=0.5, scale=0.2, size=(N_ELITES, H, 2))
    m0, v0 = submission.refit(mean, var, elites, 0.0)
    np.testing.assert_allclose(m0, elites.mean(axis=0), rtol=1e-5, atol=1e-7,
                               err_msg="alpha = 0: the new mean is the elites' mean")
    np.testing.assert_allclose(v0, elites.var(axis=0), rtol=1e-5, atol=1e-7,
                               err_msg="alpha = 0: the new variance is the elites' variance")
    m9, v9 = submission.refit(mean, var, elites, 0.9)
    assert np.abs(m9).max() < np.abs(m0).max(), "alpha = 0.9 keeps the mean close to the old one"
    assert (v9 > 0.8).all(), "alpha = 0.9 keeps the variance close to the old one (1.0)"


@pytest.mark.points(2)
def test_cem_decision_matches_reference(submission, reference):
    cases = [(quadratic([0.3, -0.2]), 0.1), (bumpy(4), 0.2), (bumpy(5), 0.0)]
    for seed, (score_fn, alpha) in enumerate(cases):
        got_a, got_m = decide(submission, score_fn, seed, alpha=alpha)
        ref_a, ref_m = decide(reference, score_fn, seed, alpha=alpha)
        assert np.shape(got_a) == (2,) and np.shape(got_m) == (H, 2), "expected [A] and [H, A]"
        np.testing.assert_allclose(got_m, ref_m, atol=1e-4, err_msg=f"final mean (case {seed})")
        np.testing.assert_allclose(got_a, ref_a, atol=1e-4, err_msg="action = first of the mean")


@pytest.mark.points(1)
def test_cem_scores_each_iteration_in_bounds(submission, reference):
    score_fn = Recorder(bumpy(6))
    decide(submission, score_fn, seed=7, n_iterations=5)
    assert len(score_fn.calls) == 5, f"score_fn called {len(score_fn.calls)} times, expected " \
                                     "once per iteration (5)"
    for seqs in score_fn.calls:
        assert seqs.shape == (K, H, 2), f"sequences of shape {seqs.shape}, expected {(K, H, 2)}"
        assert (seqs >= LOW - 1e-6).all() and (seqs <= HIGH + 1e-6).all(), \
            "samples outside the bounds: clip them to [low, high]"
    spread = [seqs.std(axis=0).mean() for seqs in score_fn.calls]
    assert spread[-1] < 0.5 * spread[0], f"the samples do not narrow down: spread {spread}"


@pytest.mark.points(1)
def test_cem_converges_to_the_optimum(submission, reference):
    target = np.array([[0.6, -0.3], [0.2, 0.5], [-0.7, 0.1], [0.0, 0.0], [0.9, 0.7]])
    action, mean = decide(submission, quadratic(target), seed=8, n_iterations=15, alpha=0.1,
                          n_samples=200, n_elites=20)
    assert np.abs(np.asarray(mean) - target).max() < 0.05, (
        f"after 15 iterations the mean is {np.round(mean, 3).tolist()}, expected about "
        f"{target.tolist()}")
    np.testing.assert_allclose(action, np.asarray(mean)[0], atol=1e-6, err_msg="action = mean[0]")
