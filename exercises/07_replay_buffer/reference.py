"""Reference for exercise 7: data aggregation in a replay buffer and the seeded 80/20 split
(thesis 3.3-3.4, Algorithm 4 rather than Algorithm 3), in plain numpy.

Algorithm 4 trains every iteration's model on all the data gathered so far, not only on
the newest iteration's; the buffer appends each iteration and, past its capacity, forgets
the oldest rows first. The model is fitted on a random split of those rows, the test rows
drawn from anywhere in the buffer. `tests/test_exercise_references.py` holds these against
`course_lib.models.ReplayBuffer` and `course_lib.models.split_indices`.
"""

import math

import numpy as np

__all__ = ["ReplayBuffer", "split_indices"]

NAMES = ("states", "actions", "next_states", "rewards", "costs")


class ReplayBuffer:
    """Every iteration's transitions (s, a, s', r, c), oldest first, at most capacity rows."""

    def __init__(self, state_dim, action_dim, capacity):
        for name, value in (("state_dim", state_dim), ("action_dim", action_dim),
                            ("capacity", capacity)):
            if int(value) != value or value < 1:
                raise ValueError(f"{name}: got {value!r}, expected a positive integer")
        self.capacity = int(capacity)
        self._shapes = ((state_dim,), (action_dim,), (state_dim,), (), ())   # per row
        self._data = [np.zeros((0, *shape)) for shape in self._shapes]

    def add_iteration(self, states, actions, next_states, rewards, costs):
        """Append one iteration's T rows; then keep only the newest ``capacity`` rows."""
        new = [np.asarray(v, dtype=np.float64)
               for v in (states, actions, next_states, rewards, costs)]
        n = len(new[3])
        for name, v, shape in zip(NAMES, new, self._shapes, strict=True):
            if v.shape != (n, *shape):
                raise ValueError(f"{name}: got shape {v.shape}, expected {(n, *shape)}")
        self._data = [np.concatenate([old, v])[-self.capacity:]
                      for old, v in zip(self._data, new, strict=True)]

    def __len__(self):
        return len(self._data[3])

    def arrays(self):
        """(states, actions, next_states, rewards, costs), oldest first (copies)."""
        return tuple(v.copy() for v in self._data)


def split_indices(n, test_fraction, seed):
    """Sorted, disjoint (train_idx, test_idx) of 0 .. n-1; ceil(n * test_fraction) test rows."""
    n_test = math.ceil(n * test_fraction)
    if not 0 < n_test < n:
        raise ValueError(f"n, test_fraction: got {n!r} and {test_fraction!r}, expected at "
                         "least one row in each part")
    perm = np.random.default_rng(seed).permutation(n)    # a seeded shuffle of all rows
    return np.sort(perm[n_test:]), np.sort(perm[:n_test])
