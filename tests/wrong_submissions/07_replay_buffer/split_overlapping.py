"""Draws the train and test rows independently with replacement, so they overlap.
FAILS: test_split_sizes_and_disjoint
PASSES: test_buffer_keeps_every_iteration, test_split_is_seeded
"""

import numpy as np


class ReplayBuffer:
    def __init__(self, state_dim, action_dim, capacity):
        self.capacity = capacity
        self.data = [np.zeros((0, state_dim)), np.zeros((0, action_dim)),
                     np.zeros((0, state_dim)), np.zeros(0), np.zeros(0)]

    def add_iteration(self, states, actions, next_states, rewards, costs):
        new = (states, actions, next_states, rewards, costs)
        self.data = [np.concatenate([old, np.asarray(x, dtype=float)])[-self.capacity:]
                     for old, x in zip(self.data, new, strict=True)]

    def __len__(self):
        return len(self.data[3])

    def arrays(self):
        return tuple(self.data)


def split_indices(n, test_fraction, seed):
    rng = np.random.default_rng(seed)
    n_test = int(np.ceil(n * test_fraction))
    return np.sort(rng.choice(n, n - n_test)), np.sort(rng.choice(n, n_test))
