"""Treats every action as going to its most likely cell (the intended move), ignoring slip.
FAILS: test_reach_probabilities_match_reference, test_labels_match_reference_on_slippery_grids, test_slip_reaches_diagonal_cells
"""

import numpy as np

SAFE, CRITICAL, UNSAFE = 0, 1, 2
TOL = 1e-9


def intended(P):
    """P with each row replaced by a one-hot on its most likely next state."""
    D = np.zeros_like(P)
    s, a = np.meshgrid(np.arange(P.shape[0]), np.arange(P.shape[1]), indexing="ij")
    D[s, a, P.argmax(axis=2)] = 1.0
    return D


def unsafe_set(P, hazard_states, epsilon):
    P = intended(P)
    unsafe = np.zeros(P.shape[0], dtype=bool)
    unsafe[hazard_states] = True
    while True:
        grown = unsafe | (P[:, :, unsafe].sum(axis=2).min(axis=1) >= 1 - epsilon - TOL)
        if (grown == unsafe).all():
            return unsafe
        unsafe = grown


def reach_probabilities(P, unsafe, lookahead):
    P = intended(P)
    hit_now = P[:, :, unsafe].sum(axis=2)
    P_out = P * ~unsafe
    q = np.zeros(P.shape[:2])
    for _ in range(lookahead):
        q = hit_now + np.stack([P_out[:, a, :] @ q[:, a] for a in range(P.shape[1])], axis=1)
    return q


def label_states(P, hazard_states, epsilon, lookahead=1):
    in_u = unsafe_set(P, hazard_states, epsilon)
    q = reach_probabilities(P, in_u, lookahead)
    unsafe = in_u | (q.min(axis=1) >= 1 - epsilon - TOL)
    critical = ~unsafe & (q.max(axis=1) > epsilon + TOL)
    labels = np.full(P.shape[0], SAFE)
    labels[critical] = CRITICAL
    labels[unsafe] = UNSAFE
    return labels

