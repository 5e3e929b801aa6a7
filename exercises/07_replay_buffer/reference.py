"""Reference for exercise 7, from the library (course_lib.models.ReplayBuffer, which tags each
row with its iteration, and course_lib.models.split_indices, scikit-learn's seeded split)."""

from course_lib.models import ReplayBuffer as LibraryBuffer
from course_lib.models import split_indices as library_split

__all__ = ["ReplayBuffer", "split_indices"]


class ReplayBuffer:
    def __init__(self, state_dim, action_dim, capacity):
        self.buffer = LibraryBuffer(state_dim, action_dim, capacity)
        self.n_iterations = 0

    def add_iteration(self, states, actions, next_states, rewards, costs):
        self.buffer.add_episode(states, actions, next_states, rewards, costs,
                                iteration=self.n_iterations)
        self.n_iterations += 1

    def __len__(self):
        return len(self.buffer)

    def arrays(self):
        t = self.buffer.arrays()
        return t.states, t.actions, t.next_states, t.rewards, t.costs


def split_indices(n, test_fraction, seed):
    return library_split(n, test_fraction, seed)
