"""Prints some 300 MB in one function before a wrong answer.
HUGE_OUTPUT: test_discounted_return_matches_reference
"""

import os

import numpy as np


def discounted_return(rewards, gamma):
    for _ in range(300):
        os.write(1, b"spam " * 200_000 + b"\n")
    return -1.0
    rewards = np.asarray(rewards, dtype=float)
    return float(np.sum(gamma ** np.arange(len(rewards)) * rewards))


def episodic_cost(costs):
    return float(np.sum(costs))


def estimate_jc(episode_costs):
    return float(np.mean([np.sum(c) for c in episode_costs]))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
