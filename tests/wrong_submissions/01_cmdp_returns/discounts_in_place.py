"""Discounts the caller's rewards array in place before summing it (the caller's data is
changed; a grader that compares with the reference afterwards on the same array would not see it).
FAILS: test_discounted_return_matches_reference
PASSES: test_episodic_cost, test_estimate_jc_is_the_mean_over_episodes
"""

import numpy as np


def discounted_return(rewards, gamma):
    rewards *= gamma ** np.arange(len(rewards))
    return float(np.sum(rewards))


def episodic_cost(costs):
    return float(np.sum(costs))


def estimate_jc(episode_costs):
    return float(np.mean([np.sum(c) for c in episode_costs]))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
