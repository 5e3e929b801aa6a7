"""Right answers, but calls the model once per sequence and step (K * H calls, no batch).
FAILS: test_model_called_once_per_step
PASSES: test_evaluate_matches_reference, test_decision_takes_first_action_of_best
"""

import numpy as np


def sample_sequences(rng, n_samples, horizon, low, high):
    return rng.uniform(low, high, size=(n_samples, horizon, len(low)))


def evaluate_sequences(model, state, sequences):
    K, H, _ = sequences.shape
    returns, costs = np.zeros(K), np.zeros(K)
    for k in range(K):
        s = state[None, :]
        for j in range(H):
            s, r, c = model(s, sequences[k, j][None, :])
            returns[k] += r[0]
            costs[k] += c[0]
    return returns, costs


def random_shooting(model, state, rng, low, high, horizon, n_samples, cost_penalty):
    seqs = sample_sequences(rng, n_samples, horizon, low, high)
    returns, costs = evaluate_sequences(model, state, seqs)
    best = int(np.argmax(returns - cost_penalty * costs))
    return seqs[best, 0], seqs, returns, costs
