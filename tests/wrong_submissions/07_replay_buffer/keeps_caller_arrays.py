"""Keeps the caller's arrays themselves and joins them only when asked: a later change the
caller makes to its arrays leaks into the stored data.
FAILS: test_buffer_keeps_copies
PASSES: test_buffer_keeps_every_iteration, test_buffer_capacity_drops_the_oldest, test_buffer_matches_reference
"""

import math

import numpy as np


class ReplayBuffer:
    def __init__(self, state_dim, action_dim, capacity):
        self.capacity, self.parts = capacity, []

    def add_iteration(self, states, actions, next_states, rewards, costs):
        self.parts.append((states, actions, next_states, rewards, costs))

    def __len__(self):
        return min(self.capacity, sum(len(p[3]) for p in self.parts))

    def arrays(self):
        return tuple(np.concatenate([p[i] for p in self.parts])[-self.capacity:]
                     for i in range(5))


def split_indices(n, test_fraction, seed):
    perm = np.random.default_rng(seed).permutation(n)
    n_test = math.ceil(n * test_fraction)
    return np.sort(perm[n_test:]), np.sort(perm[:n_test])
