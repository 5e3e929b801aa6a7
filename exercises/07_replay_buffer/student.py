"""Exercise 7: data aggregation with a replay buffer, and the train/test split (thesis 3.3-3.4,
Algorithm 4 versus Algorithm 3). Fill in the class and the function.

Algorithm 3 trains each iteration's model on the newest data only, and the loss jumps at
every iteration (Figure 23); Algorithm 4 keeps every iteration's transitions in one replay
buffer and trains on all of them.

Run `pytest exercises/07_replay_buffer` to grade this file.
"""

import numpy as np


class ReplayBuffer:
    """Transitions (s, a, s', r, c) of every iteration so far, oldest first, at most
    ``capacity`` rows: once full, the oldest rows make room for the newest.

    The buffer's data is its own: it stores copies of the arrays it is given and hands out
    copies, so a caller that later changes either kind of array does not change the buffer."""

    def __init__(self, state_dim: int, action_dim: int, capacity: int):
        raise NotImplementedError("ReplayBuffer.__init__")

    def add_iteration(self, states, actions, next_states, rewards, costs) -> None:
        """Store the T transitions one iteration collected: [T, S], [T, A], [T, S], [T], [T].

        Hint (thesis 3.4, Algorithm 4): append to what is there, do not replace it. If more
        than ``capacity`` rows would be held, drop the oldest ones (a single iteration larger
        than the capacity keeps only its newest ``capacity`` rows; exactly ``capacity`` rows
        are all kept). Store copies: the caller may reuse its arrays for the next iteration.
        """
        raise NotImplementedError("ReplayBuffer.add_iteration")

    def __len__(self) -> int:
        """Number of transitions held."""
        raise NotImplementedError("ReplayBuffer.__len__")

    def arrays(self):
        """(states, actions, next_states, rewards, costs), every row held, oldest first, as
        new arrays (changing them must not change the buffer)."""
        raise NotImplementedError("ReplayBuffer.arrays")


def split_indices(n: int, test_fraction: float, seed: int):
    """A seeded random split of the row indices 0 .. n-1 into (train_idx, test_idx).

    The test part has ceil(n * test_fraction) rows (thesis: 20 %), chosen at random, because
    consecutive transitions of one episode are nearly alike and a test set of the last rows
    would only measure the newest behaviour. Every index is in exactly one part; both
    arrays are sorted. The same seed gives the same split.
    Hint (thesis 3.3): ``np.random.default_rng(seed).permutation(n)``, then cut it in two.
    """
    raise NotImplementedError("split_indices")
