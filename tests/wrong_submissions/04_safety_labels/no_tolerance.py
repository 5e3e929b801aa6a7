"""Compares the probabilities with 1 - epsilon and epsilon exactly, without the TOL slack
the docstrings ask for: a rounding error in a sum of probabilities flips a label.
FAILS: test_unsafe_set_matches_reference, test_labels_come_from_the_unsafe_set
PASSES: test_reach_probabilities_match_reference, test_slip_reaches_diagonal_cells
"""

import numpy as np


def unsafe_set(P, hazard_states, epsilon):
    unsafe = np.zeros(P.shape[0], dtype=bool)
    unsafe[hazard_states] = True
    while True:
        grown = unsafe | (P[:, :, unsafe].sum(axis=2) >= 1 - epsilon).all(axis=1)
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
    unsafe = unsafe_set(P, hazard_states, epsilon)
    q = reach_probabilities(P, unsafe, lookahead)
    doomed = unsafe | (q >= 1 - epsilon).all(axis=1)
    labels = np.where((q > epsilon).any(axis=1), 1, 0)
    labels[doomed] = 2
    return labels
