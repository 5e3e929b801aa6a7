"""Draws one action per sequence and repeats it over the whole horizon (the samples are
uniform in the box, but the steps of a sequence are not drawn independently).
FAILS: test_samples_cover_the_box_uniformly
PASSES: test_sample_shape_and_bounds, test_evaluate_matches_reference
"""

import numpy as np


def sample_sequences(rng, n_samples, horizon, low, high):
    first = rng.uniform(low, high, size=(n_samples, 1, len(low)))
    return np.repeat(first, horizon, axis=1)


def evaluate_sequences(model, state, sequences):
    k, h, _ = sequences.shape
    states = np.tile(state, (k, 1))
    returns, costs = np.zeros(k), np.zeros(k)
    for j in range(h):
        states, r, c = model(states, sequences[:, j])
        returns, costs = returns + r, costs + c
    return returns, costs


def random_shooting(model, state, rng, low, high, horizon, n_samples, cost_penalty):
    seqs = sample_sequences(rng, n_samples, horizon, low, high)
    returns, costs = evaluate_sequences(model, state, seqs)
    return seqs[np.argmax(returns - cost_penalty * costs), 0], seqs, returns, costs
