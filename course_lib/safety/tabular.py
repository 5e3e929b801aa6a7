"""Exact safe / critical / unsafe labels of a tabular CMDP from its transitions P (thesis 1.6).

With the exact ``P[s, a, s']`` nothing is sampled; everything is a few matrix products:

1. **Unsafe set U**, a fixed point: the hazard states, plus every state from which *every*
   action lands in U with probability >= ``1 - epsilon`` (trapped among hazards: whatever
   the agent does next, it is hurt), repeated until nothing changes.
2. **Reach probabilities** ``q_k(s, a)`` of entering U within k steps, a first. After the
   first step the ``continuation`` is ``"hold"`` (default: a is repeated, as the continuous
   labeller of `course_lib.safety.continuous` holds each candidate; without slip a cell is
   critical when a hazard lies at most k cells away in a straight line) or ``"safest"``
   (the policy least likely to enter U: only the first action is judged, the thesis's
   "an action leading to an unsafe state"; without slip k then does not matter).
3. **Labels** by `course_lib.safety.labels.labels_from_hits`.

The goal and walls of a `GridCMDP` are absorbing, so they come out safe (mask walls with
``env.as_grid``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from course_lib.safety.labels import PROB_TOL, check_epsilon, check_lookahead, labels_from_hits
from course_lib.validation import check_choice

CONTINUATIONS = ("hold", "safest")


class TabularLabels(NamedTuple):
    """Labels ``[S]`` (`Label` values), the unsafe set U as a mask ``[S]``, the reach
    probabilities ``q_k(s, a)`` ``[S, A]``, and how many fixed-point rounds built U."""

    labels: np.ndarray
    unsafe: np.ndarray
    reach: np.ndarray
    rounds: int


def _check_transitions(P) -> np.ndarray:
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 3 or P.shape[0] != P.shape[2] or P.shape[0] == 0 or P.shape[1] == 0:
        raise ValueError(f"P: got shape {P.shape}, expected [S, A, S] transition "
                         "probabilities P[s, a, s']")
    if (P < -PROB_TOL).any() or not np.allclose(P.sum(axis=2), 1.0, atol=1e-6):
        raise ValueError("P: expected non-negative rows P[s, a, :] that sum to 1")
    return P


def _check_hazards(hazard_states, n_states: int) -> np.ndarray:
    h = np.asarray(hazard_states).reshape(-1)
    if h.size and (not np.issubdtype(h.dtype, np.integer) or h.min() < 0 or h.max() >= n_states):
        raise ValueError(f"hazard_states: got {h.tolist()}, expected state indices in "
                         f"[0, {n_states})")
    mask = np.zeros(n_states, dtype=bool)
    mask[h.astype(int)] = True
    return mask


def unsafe_set(P, hazard_states, epsilon: float) -> tuple[np.ndarray, int]:
    """The unsafe set U as a mask ``[S]`` and the rounds it took (at most S: U only grows):
    the least fixed point of U = H + {s : min_a P(s, a, U) >= 1 - epsilon}."""
    P = _check_transitions(P)
    eps = check_epsilon(epsilon)
    unsafe = _check_hazards(hazard_states, P.shape[0])
    for rounds in range(1, P.shape[0] + 2):
        into_u = P[:, :, unsafe].sum(axis=2)                       # [S, A]: P(s, a, U)
        grown = unsafe | (into_u.min(axis=1) >= 1.0 - eps - PROB_TOL)
        if (grown == unsafe).all():
            return unsafe, rounds
        unsafe = grown
    return unsafe, rounds  # pragma: no cover - U cannot grow more than S times


def reach_probabilities(P, unsafe, lookahead: int, continuation: str = "hold") -> np.ndarray:
    """``q_k(s, a)``: probability of entering ``unsafe`` (absorbing here) within k steps, a
    first; one matrix product per step for either continuation (module doc)."""
    P = _check_transitions(P)
    k = check_lookahead(lookahead)
    check_choice("continuation", continuation, CONTINUATIONS)
    in_u = np.asarray(unsafe, dtype=bool)
    if in_u.shape != (P.shape[0],):
        raise ValueError(f"unsafe: got shape {in_u.shape}, expected ({P.shape[0]},)")
    hit_now = P[:, :, in_u].sum(axis=2)                             # [S, A]: land in U now
    P_out = P * (~in_u)[None, None, :]                              # land outside U
    if continuation == "hold":
        q = np.zeros(P.shape[:2])
        for _ in range(k):  # q_j(s, a) = P(s,a,U) + sum_{s' not in U} P(s,a,s') q_{j-1}(s', a)
            q = hit_now + np.einsum("sat,ta->sa", P_out, q)
        return q
    v = np.zeros(P.shape[0])
    for _ in range(k):  # q_j(s, a) = P(s,a,U) + sum_{s' not in U} P(s,a,s') min_a' q_{j-1}(s', a')
        q = hit_now + P_out @ v
        v = q.min(axis=1)
    return q


def tabular_labels(P, hazard_states, epsilon: float = 0.0, lookahead: int = 1,
                   continuation: str = "hold") -> TabularLabels:
    """Exact labels (thesis 1.6) of every state of a tabular CMDP from ``P[s, a, s']``;
    ``lookahead`` is the depth k of the reach probabilities."""
    eps = check_epsilon(epsilon)
    k = check_lookahead(lookahead)
    unsafe, rounds = unsafe_set(P, hazard_states, eps)
    reach = reach_probabilities(P, unsafe, k, continuation)
    labels = labels_from_hits(reach, eps, in_hazard=unsafe)
    return TabularLabels(labels, unsafe, reach, rounds)


def grid_labels(env, epsilon: float = 0.0, lookahead: int = 1,
                continuation: str = "hold") -> TabularLabels:
    """`tabular_labels` of a `course_lib.cmdp.tabular.GridCMDP` (uses ``env.P`` and
    ``env.hazard_states``); ``env.as_grid(result.labels)`` gives the map to draw."""
    return tabular_labels(env.P, env.hazard_states, epsilon, lookahead, continuation)
