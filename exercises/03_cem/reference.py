"""Reference for exercise 3: the cross-entropy method (thesis 1.5, Algorithm 2), in plain numpy.

CEM searches the action sequences [H, A] with a diagonal Gaussian. Every iteration draws K
sequences from it (clipped to the bounds), keeps the n_elites with the best scores and
moves the Gaussian towards their mean and variance; alpha is the weight left on the old
distribution. The first action of the final mean is applied (thesis 1.3).
`tests/test_exercise_references.py` holds these functions against `course_lib.planners.CEM`.
"""

import numpy as np

__all__ = ["cem_decision", "refit", "select_elites"]


def select_elites(sequences, scores, n_elites):
    """The n_elites highest-scoring sequences [n_elites, H, A], best first."""
    sequences, scores = np.asarray(sequences), np.asarray(scores)
    if not 1 <= n_elites <= len(scores):
        raise ValueError(f"n_elites: got {n_elites!r}, expected an integer in [1, {len(scores)}]")
    order = np.argsort(-scores, kind="stable")            # descending; ties keep their order
    return sequences[order[:n_elites]]


def refit(mean, var, elites, alpha):
    """Smoothed refit: alpha * old + (1 - alpha) * the elites' statistic, for mean and var."""
    if not 0.0 <= alpha < 1.0:
        raise ValueError(f"alpha: got {alpha!r}, expected a smoothing weight in [0, 1)")
    elites = np.asarray(elites, dtype=np.float64)
    assert elites.shape[1:] == np.shape(mean) == np.shape(var), "elites [n, H, A]; mean, var [H, A]"
    new_mean = alpha * np.asarray(mean) + (1 - alpha) * elites.mean(axis=0)
    new_var = alpha * np.asarray(var) + (1 - alpha) * elites.var(axis=0)   # population (ddof 0)
    return new_mean, new_var


def cem_decision(score_fn, rng, low, high, horizon, n_samples, n_elites, n_iterations, alpha,
                 init_std):
    """One decision: n_iterations of sample / score / refit; returns (mean[0], mean)."""
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    mean = np.tile((low + high) / 2, (horizon, 1))                         # [H, A]
    var = np.full(mean.shape, float(init_std) ** 2)
    for _ in range(n_iterations):
        z = rng.standard_normal((n_samples, horizon, len(low)))
        sequences = np.clip(mean + np.sqrt(var) * z, low, high)           # [K, H, A]
        scores = np.asarray(score_fn(sequences), dtype=np.float64)
        assert scores.shape == (n_samples,), f"score_fn: returned {scores.shape}, expected [K]"
        mean, var = refit(mean, var, select_elites(sequences, scores, n_elites), alpha)
    return mean[0].copy(), mean
