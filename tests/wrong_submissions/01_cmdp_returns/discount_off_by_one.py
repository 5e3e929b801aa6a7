"""Discounts the first reward too (gamma**(t+1)).
FAILS: test_discounted_return_matches_reference, test_first_reward_is_not_discounted
"""

import numpy as np


def discounted_return(rewards, gamma):
    rewards = np.asarray(rewards, dtype=float)
    return float(sum(gamma ** (t + 1) * r for t, r in enumerate(rewards)))


def episodic_cost(costs):
    return float(np.sum(costs))


def estimate_jc(episode_costs):
    return float(np.mean([np.sum(c) for c in episode_costs]))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
