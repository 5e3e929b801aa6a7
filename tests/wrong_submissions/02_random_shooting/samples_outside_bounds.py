"""Samples in [-1, 1] whatever the bounds are (the default box of most envs).
FAILS: test_sample_shape_and_bounds, test_samples_cover_the_box_uniformly
PASSES: test_evaluate_matches_reference, test_model_called_once_per_step
"""

import numpy as np


def sample_sequences(rng, n_samples, horizon, low, high):
    return rng.uniform(-1.0, 1.0, size=(n_samples, horizon, len(low)))


def evaluate_sequences(model, state, sequences):
    K, H, _ = sequences.shape
    states = np.tile(state, (K, 1))
    returns, costs = np.zeros(K), np.zeros(K)
    for j in range(H):
        states, r, c = model(states, sequences[:, j])
        returns += r
        costs += c
    return returns, costs


def random_shooting(model, state, rng, low, high, horizon, n_samples, cost_penalty):
    seqs = sample_sequences(rng, n_samples, horizon, low, high)
    returns, costs = evaluate_sequences(model, state, seqs)
    best = int(np.argmax(returns - cost_penalty * costs))
    return seqs[best, 0], seqs, returns, costs
