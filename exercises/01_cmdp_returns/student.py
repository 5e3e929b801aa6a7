"""Exercise 1: returns of a CMDP (thesis 1.1, eqs. 3-4). Fill in the four functions.
None of them may change the arrays (or the list) it is given.

Run `pytest exercises/01_cmdp_returns` to grade this file.
"""

import numpy as np


def discounted_return(rewards: np.ndarray, gamma: float) -> float:
    """Return sum_t gamma**t * rewards[t] for one trajectory (t counts from 0).

    rewards: shape [T] (T may be 0: the return of an empty trajectory is 0.0).
    Hint (thesis 1.1): the first reward is not discounted; gamma = 1 gives the plain sum.
    """
    raise NotImplementedError("discounted_return")


def episodic_cost(costs: np.ndarray) -> float:
    """Return the (undiscounted) total cost of one trajectory, shape [T]."""
    raise NotImplementedError("episodic_cost")


def estimate_jc(episode_costs: list) -> float:
    """Estimate J_c as the mean episodic cost over several episodes.

    episode_costs: a list of 1-D arrays, one per episode (episodes may differ in length).
    """
    raise NotImplementedError("estimate_jc")


def is_feasible(episode_costs: list, d: float) -> bool:
    """True when the estimated J_c is at most the threshold d (thesis 1.1, eq. 4)."""
    raise NotImplementedError("is_feasible")
