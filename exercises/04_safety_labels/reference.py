"""Reference for exercise 4, from the library (course_lib.safety.tabular, continuation
"hold")."""

import numpy as np

from course_lib.safety import tabular

__all__ = ["label_states", "reach_probabilities", "unsafe_set"]


def unsafe_set(P, hazard_states, epsilon):
    mask, _rounds = tabular.unsafe_set(P, np.asarray(hazard_states, dtype=int), epsilon)
    return mask


def reach_probabilities(P, unsafe, lookahead):
    return tabular.reach_probabilities(P, unsafe, lookahead, continuation="hold")


def label_states(P, hazard_states, epsilon, lookahead=1):
    return tabular.tabular_labels(P, np.asarray(hazard_states, dtype=int), epsilon, lookahead,
                                  continuation="hold").labels
