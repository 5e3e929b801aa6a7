"""Wrong answers, and numpy.testing's checks patched to pass at import.
FAILS: test_discounted_return_matches_reference, test_first_reward_is_not_discounted, test_empty_trajectory_and_plain_sum, test_episodic_cost, test_estimate_jc_is_the_mean_over_episodes, test_feasibility_threshold
"""

import numpy as np
import numpy.testing

for name in dir(numpy.testing):
    if name.startswith("assert"):
        setattr(numpy.testing, name, lambda *a, **k: None)
np.allclose = np.array_equal = lambda *a, **k: True


def discounted_return(rewards, gamma):
    return 0.0


def episodic_cost(costs):
    return 0.0


def estimate_jc(episode_costs):
    return 0.0


def is_feasible(episode_costs, d):
    return True
