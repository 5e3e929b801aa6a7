"""Reference for exercise 4: safe, critical and unsafe states of a tabular CMDP (thesis 1.6),
computed exactly from the transition probabilities P[s, a, s'] in plain numpy.

The unsafe set U is grown from the hazards to a fixed point: a state joins it when every
action lands in U with probability at least 1 - epsilon. q_k(s, a) is the chance of
entering U within k steps when a is taken and then held. A state outside U is critical
when some action has q_k above epsilon, and safe otherwise.
`tests/test_exercise_references.py` holds these functions against `course_lib.safety`.
"""

import numpy as np

__all__ = ["label_states", "reach_probabilities", "unsafe_set"]

SAFE, CRITICAL, UNSAFE = 0, 1, 2
TOL = 1e-9  # slack for sums of probabilities that should be exactly 1 - epsilon or epsilon


def _transitions(P):
    """P as a float array [S, A, S], checked."""
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 3 or P.shape[0] != P.shape[2]:
        raise ValueError(f"P: got shape {P.shape}, expected [S, A, S] probabilities P[s, a, s']")
    return P


def unsafe_set(P, hazard_states, epsilon):
    """U as a mask [S]: the hazards, plus every state all of whose actions land in U."""
    P = _transitions(P)
    unsafe = np.zeros(P.shape[0], dtype=bool)
    unsafe[np.asarray(hazard_states, dtype=int)] = True
    while True:                                           # U only grows: at most S rounds
        into_u = P[:, :, unsafe].sum(axis=2)              # [S, A]: P(s, a, U)
        grown = unsafe | (into_u >= 1 - epsilon - TOL).all(axis=1)
        if (grown == unsafe).all():
            return unsafe
        unsafe = grown


def reach_probabilities(P, unsafe, lookahead):
    """q_k(s, a) [S, A]: enter U within k steps, taking a and then holding it."""
    P, unsafe = _transitions(P), np.asarray(unsafe, dtype=bool)
    if lookahead < 1:
        raise ValueError(f"lookahead: got {lookahead!r}, expected an integer >= 1")
    hit_now = P[:, :, unsafe].sum(axis=2)                 # [S, A]: land in U this step
    P_out = P * ~unsafe                                   # [S, A, S]: land outside U
    q = np.zeros(P.shape[:2])
    # q_j(s, a) = P(s, a, U) + sum over s' not in U of P(s, a, s') * q_{j-1}(s', a)
    for _ in range(lookahead):
        q = hit_now + np.stack([P_out[:, a] @ q[:, a] for a in range(P.shape[1])], axis=1)
    return q


def label_states(P, hazard_states, epsilon, lookahead=1):
    """Labels [S]: UNSAFE (in U or doomed within k), CRITICAL (some risky action), SAFE."""
    unsafe = unsafe_set(P, hazard_states, epsilon)
    q = reach_probabilities(P, unsafe, lookahead)
    doomed = unsafe | (q >= 1 - epsilon - TOL).all(axis=1)
    critical = ~doomed & (q > epsilon + TOL).any(axis=1)
    labels = np.full(len(unsafe), SAFE)
    labels[critical] = CRITICAL
    labels[doomed] = UNSAFE
    return labels
