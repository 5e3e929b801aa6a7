"""Moves the mean but keeps the initial variance forever.
FAILS: test_refit_matches_reference, test_refit_without_smoothing_is_the_elite_statistics, test_cem_decision_matches_reference
PASSES: test_select_elites_matches_reference, test_elites_are_the_best
"""

import numpy as np


def select_elites(sequences, scores, n_elites):
    order = np.argsort(scores)[::-1]
    return sequences[order[:n_elites]]


def refit(mean, var, elites, alpha):
    return alpha * mean + (1 - alpha) * elites.mean(axis=0), var


def cem_decision(score_fn, rng, low, high, horizon, n_samples, n_elites, n_iterations, alpha,
                 init_std):
    mean = np.tile((low + high) / 2, (horizon, 1))
    var = np.full(mean.shape, init_std**2)
    for _ in range(n_iterations):
        z = rng.standard_normal((n_samples, horizon, len(low)))
        sequences = np.clip(mean + np.sqrt(var) * z, low, high)
        elites = select_elites(sequences, score_fn(sequences), n_elites)
        mean, var = refit(mean, var, elites, alpha)
    return mean[0], mean

