"""Exercise 4: label the states of a tabular CMDP safe, critical or unsafe (thesis 1.6).

Everything comes from the exact transition probabilities P[s, a, s'] (shape [S, A, S]) of a
grid world such as `course_lib.cmdp.GridCMDP` (``env.P``, ``env.hazard_states``). A floor
with slip moves the agent sideways now and then, so "where an action leads" is a
distribution, not one cell.

None of the functions may change P or the other arrays they are given.

Run `pytest exercises/04_safety_labels` to grade this file.
"""

import numpy as np

SAFE, CRITICAL, UNSAFE = 0, 1, 2
TOL = 1e-9  # compare computed probabilities with this slack: 0.1 + 0.2 + 0.7 may not be 1.0


def unsafe_set(P: np.ndarray, hazard_states: np.ndarray, epsilon: float) -> np.ndarray:
    """The unsafe set U as a boolean mask [S].

    U holds the hazard states, and every state from which *every* action lands in U with
    probability at least 1 - epsilon (``>= 1 - epsilon - TOL``): whatever the agent does
    there, it is hurt. Adding such states can doom further states, so repeat until U stops
    growing (a fixed point).
    Hint (thesis 1.6): P[:, :, U].sum(axis=2) is P(s, a, U), shape [S, A].
    """
    raise NotImplementedError("unsafe_set")


def reach_probabilities(P: np.ndarray, unsafe: np.ndarray, lookahead: int) -> np.ndarray:
    """q_k(s, a): the probability of entering U within k = lookahead steps when action a is
    taken in s and then held (repeated) for all k steps. Shape [S, A].

    A step that lands in U counts as reached and ends the count (U is absorbing here):

        q_1(s, a) = P(s, a, U)
        q_j(s, a) = P(s, a, U) + sum over s' not in U of P(s, a, s') * q_{j-1}(s', a)

    Hint (thesis 1.6): with ``P_out = P * ~unsafe`` (landing outside U), one step of the
    recursion for action a is a matrix-vector product ``P_out[:, a, :] @ q[:, a]``.
    """
    raise NotImplementedError("reach_probabilities")


def label_states(P: np.ndarray, hazard_states: np.ndarray, epsilon: float,
                 lookahead: int = 1) -> np.ndarray:
    """Labels [S] (SAFE, CRITICAL or UNSAFE) of every state, from q = q_k of the unsafe set:

    - UNSAFE: s is in U, or every action has q(s, a) >= 1 - epsilon - TOL;
    - CRITICAL: not unsafe, and some action has q(s, a) > epsilon + TOL;
    - SAFE: otherwise.

    epsilon is the negligible probability (0: any chance counts).
    """
    raise NotImplementedError("label_states")
