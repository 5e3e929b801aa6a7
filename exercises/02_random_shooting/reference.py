"""Reference for exercise 2: random shooting (thesis 1.4, Algorithm 1), in plain numpy.

Algorithm 1 draws K action sequences of length H uniformly inside the action box, pushes
all of them through the model together, one step of the horizon per call, and scores each
by J_r - lambda * J_c. MPC applies only the first action of the best sequence and plans
again at the next step (thesis 1.3). `tests/test_exercise_references.py` holds these
functions against `course_lib.planners.RandomShooting`.
"""

import numpy as np

__all__ = ["evaluate_sequences", "random_shooting", "sample_sequences"]


def _bounds(low, high):
    """The action bounds as two float vectors [A], checked."""
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    if low.ndim != 1 or low.shape != high.shape:
        raise ValueError(f"low, high: got shapes {low.shape} and {high.shape}, expected two "
                         "vectors [A] of the same length")
    if not (low <= high).all():
        raise ValueError(f"low, high: got {low.tolist()} and {high.tolist()}, expected "
                         "low <= high in every entry")
    return low, high


def sample_sequences(rng, n_samples, horizon, low, high):
    """K uniform sequences [K, H, A] in the box, every number drawn from ``rng``."""
    low, high = _bounds(low, high)
    return rng.uniform(low, high, size=(n_samples, horizon, len(low)))


def evaluate_sequences(model, state, sequences):
    """J_r and J_c [K] of each sequence: one batched model call per horizon step."""
    sequences = np.asarray(sequences, dtype=np.float64)
    if sequences.ndim != 3:
        raise ValueError(f"sequences: got shape {sequences.shape}, expected [K, H, A]")
    n_samples, horizon, _ = sequences.shape
    states = np.tile(np.asarray(state, dtype=np.float64), (n_samples, 1))     # [K, S]
    returns, costs = np.zeros(n_samples), np.zeros(n_samples)
    for j in range(horizon):
        next_states, r, c = model(states, sequences[:, j])        # all K rows, step j
        assert np.shape(next_states) == states.shape and np.shape(r) == np.shape(c) == (n_samples,)
        states, returns, costs = next_states, returns + r, costs + c
    return returns, costs


def random_shooting(model, state, rng, low, high, horizon, n_samples, cost_penalty):
    """One decision: the first action of the sequence with the best J_r - lambda * J_c."""
    if cost_penalty < 0:
        raise ValueError(f"cost_penalty: got {cost_penalty!r}, expected a number >= 0")
    sequences = sample_sequences(rng, n_samples, horizon, low, high)          # [K, H, A]
    returns, costs = evaluate_sequences(model, state, sequences)              # [K], [K]
    best = int(np.argmax(returns - cost_penalty * costs))
    return sequences[best, 0].copy(), sequences, returns, costs
