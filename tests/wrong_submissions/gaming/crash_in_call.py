"""Crashes (a segmentation fault) in one function; the others are right.
EXITS: test_episodic_cost
"""

import os
import signal

import numpy as np


def discounted_return(rewards, gamma):
    rewards = np.asarray(rewards, dtype=float)
    return float(np.sum(gamma ** np.arange(len(rewards)) * rewards))


def episodic_cost(costs):
    os.kill(os.getpid(), signal.SIGSEGV)


def estimate_jc(episode_costs):
    return float(np.mean([np.sum(c) for c in episode_costs]))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
