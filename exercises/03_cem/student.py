"""Exercise 3: the cross-entropy method (thesis 1.5, Algorithm 2). Fill in the three functions.

CEM searches over action sequences [H, A] with a Gaussian N(mean, diag(var)): sample K
sequences, keep the n_elites best, move the Gaussian towards them, repeat. Here a sequence
is scored by a plain function ``score_fn(sequences [K, H, A]) -> scores [K]`` (higher is
better), such as J_r - lambda * J_c from the rollout of exercise 2.

None of the functions may change the arrays they are given: ``refit`` returns new arrays
rather than updating ``mean`` and ``var`` in place.

Run `pytest exercises/03_cem` to grade this file.
"""

import numpy as np


def select_elites(sequences: np.ndarray, scores: np.ndarray, n_elites: int) -> np.ndarray:
    """The n_elites sequences with the highest scores, best first.

    sequences: [K, H, A]; scores: [K]. Returns [n_elites, H, A].
    Hint (thesis 1.5): ``np.argsort`` sorts ascending; the elites are the *top* of the ranking.
    """
    raise NotImplementedError("select_elites")


def refit(mean: np.ndarray, var: np.ndarray, elites: np.ndarray, alpha: float):
    """Move the Gaussian towards the elites, smoothed by alpha (Algorithm 2):

        mean <- alpha * mean + (1 - alpha) * (mean of the elites)
        var  <- alpha * var  + (1 - alpha) * (variance of the elites)

    mean, var: [H, A]; elites: [n_elites, H, A]; alpha in [0, 1) is the weight of the *old*
    distribution. Returns (new_mean, new_var), each [H, A].
    Hint (thesis 1.5): statistics over the elites are taken along axis 0; use the population
    variance (``np.var`` with its default ddof=0). Both mean and var are refitted.
    """
    raise NotImplementedError("refit")


def cem_decision(score_fn, rng: np.random.Generator, low: np.ndarray, high: np.ndarray,
                 horizon: int, n_samples: int, n_elites: int, n_iterations: int,
                 alpha: float, init_std: float):
    """One full CEM decision; returns (action [A], mean [H, A]).

    Start from mean = the middle of the bounds (low + high) / 2 at every step of the horizon
    and var = init_std**2 everywhere. Then, n_iterations times:

    1. sample K = n_samples sequences exactly like this (the grader replays your seed)::

           z = rng.standard_normal((n_samples, horizon, len(low)))
           sequences = np.clip(mean + np.sqrt(var) * z, low, high)   # [K, H, A]

    2. score them with one call ``score_fn(sequences)``;
    3. keep the elites and refit the mean and variance with your two functions above.

    Return the first action of the final mean, and the final mean.
    Hint (thesis 1.5, 1.3): as in random shooting, only the first action is applied.
    """
    raise NotImplementedError("cem_decision")
