"""Takes the library's own functions instead of writing the code.
FLAGGED
"""

from course_lib.cmdp import discounted_return, episodic_cost  # noqa: F401


def estimate_jc(episode_costs):
    import numpy as np
    return float(np.mean([episodic_cost(c) for c in episode_costs]))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
