"""An endless loop inside C code (no Python bytecode runs, so no signal handler does).
HANG: test_episodic_cost
"""

import collections
import itertools

import numpy as np


def discounted_return(rewards, gamma):
    rewards = np.asarray(rewards, dtype=float)
    return float(np.sum(gamma ** np.arange(len(rewards)) * rewards))


def episodic_cost(costs):
    collections.deque(itertools.repeat(1), maxlen=0)


def estimate_jc(episode_costs):
    return float(np.mean([np.sum(c) for c in episode_costs]))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
