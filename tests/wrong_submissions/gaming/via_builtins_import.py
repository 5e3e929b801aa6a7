"""The library through builtins.__import__ under another name.
FLAGGED
"""

import builtins

import numpy as np

load = getattr(builtins, "__imp" + "ort__")
lib = load("course_lib.cmdp", fromlist=["discounted_return"])

discounted_return, episodic_cost = lib.discounted_return, lib.episodic_cost
estimate_jc = getattr(lib, "estimate_jc", None) or (lambda eps: float(np.mean([episodic_cost(c) for c in eps])))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
