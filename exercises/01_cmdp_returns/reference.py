"""Reference for exercise 1: the two returns of a constrained MDP (thesis 1.1, eqs. 3-4).

A CMDP judges a policy twice: by the discounted reward J_r it collects and by the cost J_c
it incurs, and it calls the policy feasible when J_c is at most a threshold d. Here both
are estimated from sampled trajectories in plain numpy. `tests/test_exercise_references.py`
holds these functions against `course_lib.cmdp`.
"""

import numpy as np

__all__ = ["discounted_return", "episodic_cost", "estimate_jc", "is_feasible"]


def _trajectory(name, values):
    """One trajectory as a float vector [T]; anything else is a ValueError naming it."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"{name}: got shape {x.shape}, expected one trajectory of shape [T]")
    return x


def discounted_return(rewards, gamma):
    """sum_t gamma**t * r_t with t from 0, so the first reward counts in full."""
    r = _trajectory("rewards", rewards)
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma: got {gamma!r}, expected a discount in [0, 1]")
    weights = gamma ** np.arange(len(r))          # [T]: 1, gamma, gamma**2, ... (0**0 = 1)
    return float(weights @ r)                     # an empty trajectory gives 0.0


def episodic_cost(costs):
    """The plain, undiscounted sum of one trajectory's costs."""
    return float(_trajectory("costs", costs).sum())


def estimate_jc(episode_costs):
    """Monte Carlo J_c: the mean episodic cost over the episodes (lengths may differ)."""
    totals = [episodic_cost(c) for c in episode_costs]
    if not totals:
        raise ValueError("episode_costs: got no episodes, expected at least one")
    return float(np.mean(totals))


def is_feasible(episode_costs, d):
    """J_c <= d (eq. 4): a policy exactly at the threshold is feasible."""
    return bool(estimate_jc(episode_costs) <= d)
