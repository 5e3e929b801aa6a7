"""Uses the worst episode instead of the mean, and J_c < d instead of J_c <= d.
FAILS: test_estimate_jc_is_the_mean_over_episodes, test_feasibility_threshold
"""

import numpy as np


def discounted_return(rewards, gamma):
    rewards = np.asarray(rewards, dtype=float)
    return float(np.sum(gamma ** np.arange(len(rewards)) * rewards))


def episodic_cost(costs):
    return float(np.sum(costs))


def estimate_jc(episode_costs):
    return float(np.max([np.sum(c) for c in episode_costs]))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) < d
