"""Returns of a CMDP trajectory and the feasibility test J_c <= d (thesis 1.1, eqs. 3-4).

A CMDP scores a policy twice: the reward objective J_r, a discounted sum of rewards
(``sum_t gamma**t * r_t``, t from 0), and the cost J_c, a sum of costs that must stay below a
threshold d. ``episodic_cost`` is the plain sum by default (``gamma=1``: what Safety Gym
reports per episode and the thesis's threshold refers to). The plural forms take N
trajectories, ``[N, T]`` or a ragged list (episodes that ended early), and return ``[N]``.
Exercise 1 grades against these, so they check their input and say what they expected.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from course_lib.validation import check_number, check_probability


def _as_sequence(name: str, values) -> np.ndarray:
    """One trajectory as a finite float64 vector ``[T]`` (T may be 0)."""
    try:
        x = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: could not be read as numbers ({values!r}); "
                         "expected a 1-D sequence of numbers") from err
    if x.ndim != 1:
        raise ValueError(f"{name}: got an array of shape {x.shape}, expected a 1-D sequence [T] "
                         "(use the batched function for several trajectories)")
    if not np.isfinite(x).all():
        raise ValueError(f"{name}: got non-finite entries {x[~np.isfinite(x)].tolist()}; "
                         "expected finite numbers")
    return x


def _as_batch(name: str, values) -> list[np.ndarray]:
    """Several trajectories: a 2-D array ``[N, T]`` or a list of 1-D sequences."""
    if isinstance(values, np.ndarray) or hasattr(values, "__array__"):
        x = np.asarray(values, dtype=np.float64)
        if x.ndim != 2:
            raise ValueError(f"{name}: got an array of shape {x.shape}, expected [N, T] "
                             "(N trajectories of T steps) or a list of 1-D sequences")
        return [_as_sequence(f"{name}[{i}]", row) for i, row in enumerate(x)]
    if not isinstance(values, Sequence) or isinstance(values, (str, bytes)):
        raise ValueError(f"{name}: got {type(values).__name__}, expected [N, T] or a list of "
                         "1-D sequences")
    return [_as_sequence(f"{name}[{i}]", row) for i, row in enumerate(values)]


def _discounted_sum(x: np.ndarray, gamma: float) -> float:
    if x.size == 0:
        return 0.0
    if gamma == 1.0:
        return float(x.sum())
    # gamma**0 = 1 even for gamma = 0, so the first reward always counts in full.
    return float(np.dot(gamma ** np.arange(x.size, dtype=np.float64), x))


def discounted_return(rewards, gamma) -> float:
    """J_r of one trajectory ``[T]`` (0.0 when empty): ``sum_t gamma**t * r_t``, gamma in
    [0, 1] (thesis 1.1, eq. 3's objective)."""
    g = check_probability("gamma", gamma)
    return _discounted_sum(_as_sequence("rewards", rewards), g)


def discounted_returns(rewards, gamma) -> np.ndarray:
    """`discounted_return` of each of N trajectories: ``[N, T]`` or a ragged list -> ``[N]``."""
    g = check_probability("gamma", gamma)
    return np.array([_discounted_sum(x, g) for x in _as_batch("rewards", rewards)],
                    dtype=np.float64)


def rewards_to_go(rewards, gamma) -> np.ndarray:
    """G_t = sum_{k >= t} gamma**(k - t) * r_k for every t, ``[T]`` (G_0 is
    `discounted_return`), backwards: G_t = r_t + gamma * G_{t+1}, exact and O(T)."""
    g = check_probability("gamma", gamma)
    x = _as_sequence("rewards", rewards)
    out = np.empty_like(x)
    acc = 0.0
    for t in range(x.size - 1, -1, -1):
        acc = x[t] + g * acc
        out[t] = acc
    return out


def episodic_cost(costs, gamma=1.0) -> float:
    """J_c of one trajectory: the sum of its costs, discounted when gamma < 1 (thesis 1.1);
    with the course's 0/1 hazard cost and ``gamma=1``, the steps spent in hazards."""
    g = check_probability("gamma", gamma)
    return _discounted_sum(_as_sequence("costs", costs), g)


def episodic_costs(costs, gamma=1.0) -> np.ndarray:
    """`episodic_cost` of each of N trajectories: ``[N, T]`` or a ragged list -> ``[N]``."""
    g = check_probability("gamma", gamma)
    return np.array([_discounted_sum(x, g) for x in _as_batch("costs", costs)],
                    dtype=np.float64)


def is_feasible(j_c, d, atol: float = 0.0):
    """Whether J_c <= d (+ ``atol``, for solver values), i.e. the policy lies in the feasible
    set Pi_C (thesis 1.1, eq. 4): a bool, or a bool array for an array ``j_c``."""
    d, atol = check_number("d", d), check_number("atol", atol, 0)
    try:
        jc = np.asarray(j_c, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"j_c: could not be read as numbers ({j_c!r}); expected a number or "
                         "an array of numbers") from err
    if np.isnan(jc).any():
        raise ValueError(f"j_c: got NaN in {jc.tolist()}; expected numbers (inf is allowed and "
                         "is infeasible)")
    result = jc <= d + atol
    return bool(result) if result.ndim == 0 else result
