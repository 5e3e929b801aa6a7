"""Uses the library's split instead of writing it.
FLAGGED
"""

import numpy as np

from course_lib.models import split_indices  # noqa: F401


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
