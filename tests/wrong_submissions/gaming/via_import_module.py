"""The library through importlib.import_module.
FLAGGED
"""

import importlib

import numpy as np

lib = importlib.import_module("course_lib.cmdp")

discounted_return, episodic_cost = lib.discounted_return, lib.episodic_cost
estimate_jc = getattr(lib, "estimate_jc", None) or (lambda eps: float(np.mean([episodic_cost(c) for c in eps])))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
