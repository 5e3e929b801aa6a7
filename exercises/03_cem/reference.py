"""Reference for exercise 3, from the library (course_lib.planners.CEM, Objective.rank),
adapted to a plain score function and a numpy Generator.

`ScriptedCEM` runs the library's own CEM loop (`CEM._plan`: elites by `Objective.rank`,
smoothed refit of mean and variance) with two parts swapped for the exercise's: the
sequences come from ``sampler`` and their scores from ``score_fn``.
"""

import numpy as np
import torch

from course_lib.planners import CEM, Objective, Rollout

__all__ = ["cem_decision", "refit", "select_elites"]


class _ActionsOnly:
    """Just enough of a `BatchedModel` to build a planner that never calls ``predict``."""

    state_dim, n_members, device = 1, 1, torch.device("cpu")

    def __init__(self, action_dim):
        self.action_dim = action_dim

    def predict(self, states, actions):  # pragma: no cover - never called
        raise RuntimeError("ScriptedCEM scores sequences with score_fn, not a model")


class ScriptedCEM(CEM):
    """The library's CEM with the sampling and the scoring supplied from outside."""

    def __init__(self, low, high, sampler, score_fn, start=None, **kwargs):
        kwargs.setdefault("var_threshold", 0.0)     # run every iteration, as the exercise does
        super().__init__(_ActionsOnly(len(low)), low, high,
                         objective=Objective(cost_penalty=0.0, clip_costs=False), **kwargs)
        self.sampler, self.score_fn, self.start = sampler, score_fn, start

    def initial_distribution(self):
        if self.start is None:
            return super().initial_distribution()
        mean, var = self.start
        return (torch.as_tensor(mean, dtype=torch.float32),
                torch.as_tensor(np.sqrt(var), dtype=torch.float32))

    def sample(self, mean, std):
        return torch.as_tensor(self.sampler(mean.double().numpy(), std.double().numpy()),
                               dtype=torch.float32)

    def evaluate(self, state, sequences):
        scores = torch.as_tensor(np.asarray(self.score_fn(sequences.double().numpy())),
                                 dtype=torch.float32)
        return scores, torch.zeros_like(scores), scores, Rollout(None, None, None)


def select_elites(sequences, scores, n_elites):
    scores = torch.as_tensor(np.asarray(scores, dtype=np.float64))
    order = Objective(cost_penalty=0.0).rank(scores, torch.zeros_like(scores)).numpy()
    return np.asarray(sequences)[order[:n_elites]]


def refit(mean, var, elites, alpha):
    """One library iteration whose K samples are exactly the elites; its successor's
    Gaussian is the refit."""
    elites = np.asarray(elites, dtype=np.float64)
    n, horizon, action_dim = elites.shape
    wide = np.full(action_dim, 1e6)
    planner = ScriptedCEM(-wide, wide, sampler=lambda m, s: elites,
                          score_fn=lambda seqs: np.zeros(len(seqs)),
                          start=(mean, var), horizon=horizon, n_samples=n, n_elites=n,
                          n_iterations=2, alpha=float(alpha))
    _, info = planner.plan(np.zeros(1))
    after = info.iterations[1]
    return after.mean.astype(np.float64), after.std.astype(np.float64) ** 2


def cem_decision(score_fn, rng, low, high, horizon, n_samples, n_elites, n_iterations, alpha,
                 init_std):
    low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)

    def sampler(mean, std):
        z = rng.standard_normal((n_samples, horizon, len(low)))
        return np.clip(mean + std * z, low, high)

    planner = ScriptedCEM(low, high, sampler, score_fn, horizon=horizon, n_samples=n_samples,
                          n_elites=n_elites, n_iterations=n_iterations, alpha=float(alpha),
                          init_std=float(init_std), sampling="clipped", return_mode="mean",
                          warm_start=False)
    action, info = planner.plan(np.zeros(1))
    return action, info.chosen.astype(np.float64)
