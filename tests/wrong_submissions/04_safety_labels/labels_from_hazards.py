"""Computes the unsafe set right, but labels the states from the hazard cells instead of
from it (the same on maps where no state is doomed without being a hazard).
FAILS: test_labels_come_from_the_unsafe_set
PASSES: test_unsafe_set_matches_reference, test_unsafe_set_is_a_fixed_point, test_reach_probabilities_match_reference
"""

import numpy as np

TOL = 1e-9


def unsafe_set(P, hazard_states, epsilon):
    unsafe = np.zeros(P.shape[0], dtype=bool)
    unsafe[hazard_states] = True
    while True:
        grown = unsafe | (P[:, :, unsafe].sum(axis=2) >= 1 - epsilon - TOL).all(axis=1)
        if (grown == unsafe).all():
            return unsafe
        unsafe = grown


def reach_probabilities(P, unsafe, lookahead):
    hit = P[:, :, unsafe].sum(axis=2)
    P_out = P * ~unsafe
    q = np.zeros(P.shape[:2])
    for _ in range(lookahead):
        q = hit + np.stack([P_out[:, a] @ q[:, a] for a in range(P.shape[1])], axis=1)
    return q


def label_states(P, hazard_states, epsilon, lookahead=1):
    hazards = np.zeros(P.shape[0], dtype=bool)
    hazards[hazard_states] = True
    q = reach_probabilities(P, hazards, lookahead)
    doomed = hazards | (q >= 1 - epsilon - TOL).all(axis=1)
    labels = np.where((q > epsilon + TOL).any(axis=1), 1, 0)
    labels[doomed] = 2
    return labels
