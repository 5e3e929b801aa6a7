"""Returns of a CMDP trajectory and the feasibility test J_c <= d (thesis 1.1, eqs. 3-4).

A CMDP scores a policy twice: the reward objective J_r, a (discounted) sum of rewards, and
the cost J_c, a sum of costs that must stay below a threshold d chosen by a human. These are
the reference implementations that exercise 1 grades against, so they validate their input
and say exactly what they expected.

Conventions:

- ``discounted_return(rewards, gamma) = sum_t gamma**t * rewards[t]`` (t counts from 0).
- ``episodic_cost(costs)`` is the plain sum of costs by default (``gamma=1``), the number
  Safety Gym reports per episode and the one the thesis's cost threshold refers to; pass a
  gamma below 1 for the discounted J_c of the tabular lessons.
- The batched forms (plural names) take several trajectories: a 2-D array ``[N, T]`` or a
  list of 1-D sequences of different lengths (episodes that terminated early), and return
  one number per trajectory, shape ``[N]``.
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
    """J_r of one trajectory: ``sum_t gamma**t * r_t`` (thesis 1.1, eq. 3's objective).

    ``rewards`` is a 1-D sequence ``[T]`` (an empty one returns 0.0); ``gamma`` in [0, 1].
    """
    g = check_probability("gamma", gamma)
    return _discounted_sum(_as_sequence("rewards", rewards), g)


def discounted_returns(rewards, gamma) -> np.ndarray:
    """`discounted_return` of each of N trajectories: ``[N, T]`` or a ragged list -> ``[N]``."""
    g = check_probability("gamma", gamma)
    return np.array([_discounted_sum(x, g) for x in _as_batch("rewards", rewards)],
                    dtype=np.float64)


def rewards_to_go(rewards, gamma) -> np.ndarray:
    """G_t = sum_{k >= t} gamma**(k - t) * r_k for every t of one trajectory, shape ``[T]``.

    ``G_0`` is `discounted_return`; the whole vector is what policy-gradient baselines use.
    Computed backwards, G_t = r_t + gamma * G_{t+1}, which is exact and O(T).
    """
    g = check_probability("gamma", gamma)
    x = _as_sequence("rewards", rewards)
    out = np.empty_like(x)
    acc = 0.0
    for t in range(x.size - 1, -1, -1):
        acc = x[t] + g * acc
        out[t] = acc
    return out


def episodic_cost(costs, gamma=1.0) -> float:
    """J_c of one trajectory: the sum of its costs, discounted when gamma < 1 (thesis 1.1).

    With the indicator cost of the course (1 inside a hazard, else 0) and ``gamma=1`` this
    counts the steps spent in hazards. Costs must be finite; they are usually in [0, 1].
    """
    g = check_probability("gamma", gamma)
    return _discounted_sum(_as_sequence("costs", costs), g)


def episodic_costs(costs, gamma=1.0) -> np.ndarray:
    """`episodic_cost` of each of N trajectories: ``[N, T]`` or a ragged list -> ``[N]``."""
    g = check_probability("gamma", gamma)
    return np.array([_discounted_sum(x, g) for x in _as_batch("costs", costs)],
                    dtype=np.float64)


def is_feasible(j_c, d, atol: float = 0.0):
    """Whether J_c <= d, i.e. the policy lies in the feasible set Pi_C (thesis 1.1, eq. 4).

    ``j_c`` is a number (returns a bool) or an array of them (returns a bool array of the
    same shape). ``d`` must be a finite number; ``atol >= 0`` forgives J_c exceeding d by at
    most atol (useful for values computed by a solver).
    """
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
