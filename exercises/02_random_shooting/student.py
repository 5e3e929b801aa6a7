"""Exercise 2: random shooting (thesis 1.4, Algorithm 1). Fill in the three functions.

A model here is a plain Python function on numpy arrays that predicts one step for a batch
of K rows at once:

    next_states, rewards, costs = model(states, actions)   # [K, S], [K, A] -> [K, S], [K], [K]

None of the functions may change the arrays they are given.

Run `pytest exercises/02_random_shooting` to grade this file.
"""

import numpy as np


def sample_sequences(rng: np.random.Generator, n_samples: int, horizon: int,
                     low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """K = n_samples action sequences of length H = horizon, uniform in the box [low, high].

    low, high: shape [A], the action bounds (they may differ from one action entry to the next).
    Returns shape [K, H, A]. Draw every random number from ``rng``, so that a seed fixes the plan.
    Hint (thesis 1.4, Algorithm 1 line 2): ``rng.uniform`` broadcasts array bounds over a
    ``size=(K, H, A)``.
    """
    raise NotImplementedError("sample_sequences")


def evaluate_sequences(model, state: np.ndarray, sequences: np.ndarray):
    """Predicted J_r and J_c of each sequence: its rewards and its costs summed over H steps.

    state: shape [S], the observed s_t where every sequence starts.
    sequences: shape [K, H, A].
    Returns (returns [K], costs [K]).
    Hint (thesis 1.4): keep all K predicted states in one array and call ``model`` once per
    step j, never once per sequence::

        states = np.tile(state, (K, 1))                            # [K, S]
        next_states, r, c = model(states, sequences[:, j])         # one batched step
        assert r.shape == (K,) and next_states.shape == states.shape
    """
    raise NotImplementedError("evaluate_sequences")


def random_shooting(model, state: np.ndarray, rng: np.random.Generator, low: np.ndarray,
                    high: np.ndarray, horizon: int, n_samples: int, cost_penalty: float):
    """One decision of random shooting: sample K sequences, evaluate them, keep the best.

    The best sequence has the highest score J_r - cost_penalty * J_c (lambda = cost_penalty).
    Returns (action [A], sequences [K, H, A], returns [K], costs [K]), where ``action`` is the
    action the agent applies now.
    Hint (thesis 1.3-1.4): MPC applies only the first action of the best sequence; the rest
    of it is thrown away and planned again at the next step.
    """
    raise NotImplementedError("random_shooting")
