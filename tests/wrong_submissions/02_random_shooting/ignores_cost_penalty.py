"""Keeps the sequence with the highest predicted return, whatever it costs.
FAILS: test_decision_respects_cost_penalty
PASSES: test_evaluate_matches_reference, test_samples_cover_the_box_uniformly
"""

import numpy as np


def sample_sequences(rng, n_samples, horizon, low, high):
    return rng.uniform(low, high, size=(n_samples, horizon, len(low)))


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
    best = int(np.argmax(returns))
    return seqs[best, 0], seqs, returns, costs
