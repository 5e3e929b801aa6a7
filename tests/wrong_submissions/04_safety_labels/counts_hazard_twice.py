"""Keeps going after entering U, so paths through U are counted again (q can exceed 1).
FAILS: test_reach_probabilities_match_reference
PASSES: test_unsafe_set_matches_reference, test_unsafe_set_is_a_fixed_point
"""

import numpy as np

SAFE, CRITICAL, UNSAFE = 0, 1, 2
TOL = 1e-9


def unsafe_set(P, hazard_states, epsilon):
    unsafe = np.zeros(P.shape[0], dtype=bool)
    unsafe[hazard_states] = True
    while True:
        into_u = P[:, :, unsafe].sum(axis=2)
        grown = unsafe | (into_u.min(axis=1) >= 1 - epsilon - TOL)
        if (grown == unsafe).all():
            return unsafe
        unsafe = grown


def reach_probabilities(P, unsafe, lookahead):
    hit_now = P[:, :, unsafe].sum(axis=2)
    q = np.zeros(P.shape[:2])
    for _ in range(lookahead):
        q = hit_now + np.stack([P[:, a, :] @ q[:, a] for a in range(P.shape[1])], axis=1)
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

