"""Reference for exercise 1, from the library (course_lib.cmdp.returns)."""

import numpy as np

from course_lib.cmdp import returns

__all__ = ["discounted_return", "episodic_cost", "estimate_jc", "is_feasible"]


def discounted_return(rewards, gamma):
    return returns.discounted_return(rewards, gamma)


def episodic_cost(costs):
    return returns.episodic_cost(costs)


def estimate_jc(episode_costs):
    return float(np.mean(returns.episodic_costs(list(episode_costs))))


def is_feasible(episode_costs, d):
    return bool(returns.is_feasible(estimate_jc(episode_costs), d))
