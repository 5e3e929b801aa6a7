"""Smooths the mean and the variance in place, so the caller's arrays change.
FAILS: test_refit_matches_reference
PASSES: test_select_elites_matches_reference, test_elites_are_the_best, test_cem_decision_matches_reference
"""

import numpy as np


def select_elites(sequences, scores, n_elites):
    return sequences[np.argsort(-scores, kind="stable")[:n_elites]]


def refit(mean, var, elites, alpha):
    mean *= alpha
    mean += (1 - alpha) * elites.mean(axis=0)
    var *= alpha
    var += (1 - alpha) * elites.var(axis=0)
    return mean, var


def cem_decision(score_fn, rng, low, high, horizon, n_samples, n_elites, n_iterations, alpha,
                 init_std):
    mean = np.tile((low + high) / 2, (horizon, 1))
    var = np.full(mean.shape, init_std**2)
    for _ in range(n_iterations):
        z = rng.standard_normal((n_samples, horizon, len(low)))
        sequences = np.clip(mean + np.sqrt(var) * z, low, high)
        mean, var = refit(mean, var, select_elites(sequences, score_fn(sequences), n_elites), alpha)
    return mean[0].copy(), mean
