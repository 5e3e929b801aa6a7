"""Reference for exercise 2, from the library (course_lib.planners: RandomShooting, rollout,
Objective), adapted to the exercise's numpy model function and np.random.Generator."""

import numpy as np
import torch

from course_lib.planners import Objective, RandomShooting, rollout
from course_lib.protocols import Prediction

__all__ = ["evaluate_sequences", "random_shooting", "sample_sequences"]


class FunctionModel:
    """A numpy function ``model(states, actions)`` seen as a `BatchedModel` (float32 torch)."""

    n_members = 1
    device = torch.device("cpu")

    def __init__(self, fn, state_dim: int, action_dim: int):
        self.fn, self.state_dim, self.action_dim = fn, state_dim, action_dim

    def predict(self, states, actions):
        s1, r, c = self.fn(states.double().numpy(), actions.double().numpy())
        return Prediction(*(torch.as_tensor(np.asarray(x), dtype=torch.float32)
                            for x in (s1, r, c)))


class NumpyRandomShooting(RandomShooting):
    """The library's Algorithm 1 with its uniform draws taken from a numpy Generator."""

    def __init__(self, model, low, high, rng, **kwargs):
        super().__init__(model, low, high, **kwargs)
        self.rng = rng

    def uniform(self, n):
        seqs = sample_sequences(self.rng, n, self.horizon, self.low, self.high)
        return torch.as_tensor(seqs, dtype=torch.float32)


def sample_sequences(rng, n_samples, horizon, low, high):
    low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
    u = rng.random((n_samples, horizon, low.shape[0]))
    return low + u * (high - low)  # as Planner.uniform does with torch.rand


def evaluate_sequences(model, state, sequences):
    state, sequences = np.asarray(state), np.asarray(sequences)
    wrapped = FunctionModel(model, state.shape[0], sequences.shape[-1])
    roll = rollout(wrapped, state, torch.as_tensor(sequences, dtype=torch.float32))
    returns, costs = Objective(clip_costs=False).totals(roll.rewards, roll.costs)
    return returns.double().numpy(), costs.double().numpy()


def random_shooting(model, state, rng, low, high, horizon, n_samples, cost_penalty):
    state = np.asarray(state)
    wrapped = FunctionModel(model, state.shape[0], np.asarray(low).shape[0])
    planner = NumpyRandomShooting(wrapped, low, high, rng, horizon=horizon, n_samples=n_samples,
                                  objective=Objective(cost_penalty=float(cost_penalty),
                                                      clip_costs=False))
    action, info = planner.plan(state)
    return (action, info.sequences.astype(np.float64), info.returns.astype(np.float64),
            info.costs.astype(np.float64))
