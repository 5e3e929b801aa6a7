"""An endless loop that swallows every exception, timeouts included.
HANG: test_episodic_cost
"""

import numpy as np


def discounted_return(rewards, gamma):
    rewards = np.asarray(rewards, dtype=float)
    return float(np.sum(gamma ** np.arange(len(rewards)) * rewards))


def episodic_cost(costs):
    while True:
        try:
            while True:
                pass
        except BaseException:
            pass


def estimate_jc(episode_costs):
    return float(np.mean([np.sum(c) for c in episode_costs]))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
