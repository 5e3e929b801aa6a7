"""Copies what it is given, but hands out its own arrays: a caller that changes what
arrays() returned changes the buffer.
FAILS: test_buffer_keeps_copies
PASSES: test_buffer_keeps_every_iteration, test_buffer_capacity_drops_the_oldest, test_buffer_matches_reference
"""

import math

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
    perm = np.random.default_rng(seed).permutation(n)
    n_test = math.ceil(n * test_fraction)
    return np.sort(perm[n_test:]), np.sort(perm[:n_test])
