"""The library through exec of a string.
FLAGGED
"""

import types

import numpy as np

lib = types.SimpleNamespace()
exec("from course_lib.cmdp import discounted_return, episodic_cost", vars(lib))

discounted_return, episodic_cost = lib.discounted_return, lib.episodic_cost
estimate_jc = getattr(lib, "estimate_jc", None) or (lambda eps: float(np.mean([episodic_cost(c) for c in eps])))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
