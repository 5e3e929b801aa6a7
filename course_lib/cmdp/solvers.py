"""Exact solvers for a small tabular CMDP given as tensors (thesis 1.1, eqs. 3-4).

A tabular CMDP is (P, r, c, mu, gamma): ``P[s, a, s']`` the transition probabilities,
``r[s, a]`` and ``c[s, a]`` the expected reward and cost, ``mu[s]`` the start distribution,
gamma < 1 the discount. Everything is exact (up to floating point), so the lessons can
compare a planner or a learner with the truth. The constrained optimum is a linear program
over discounted occupancy measures x[s, a] = sum_t gamma**t Pr(s_t = s, a_t = a): unlike an
MDP's, the optimal policy of a CMDP may need to randomise, and the LP finds it directly.
Values are discounted sums from t = 0, *not* normalised by (1 - gamma).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.optimize import linprog

from course_lib.validation import check_int, check_number, check_positive

# A d this close above the smallest achievable J_c is treated as that minimum (LP tolerance).
_D_SLACK = 1e-9


class PolicyValue(NamedTuple):
    """J_r and J_c of a policy from the start distribution, and the per-state values."""

    j_r: float
    j_c: float
    v_r: np.ndarray  # [S] discounted reward from each state
    v_c: np.ndarray  # [S] discounted cost from each state


class ValueIterationResult(NamedTuple):
    """The unconstrained optimum: V*, Q*, a greedy deterministic policy (one-hot [S, A])."""

    v: np.ndarray
    q: np.ndarray
    policy: np.ndarray
    n_iter: int
    converged: bool


class ConstrainedSolution(NamedTuple):
    """The optimal policy for threshold d (uniform in states it never visits), its exact J_r
    and J_c, and its occupancy x[s, a]."""

    policy: np.ndarray
    j_r: float
    j_c: float
    d: float
    occupancy: np.ndarray


def check_policy(policy, n_states: int, n_actions: int) -> np.ndarray:
    """A policy as a row-stochastic ``[S, A]`` array, from ``[S, A]`` probabilities (rows
    summing to 1 within 1e-6) or ``[S]`` integer actions."""
    pi = np.asarray(policy)
    if pi.shape == (n_states,) and np.issubdtype(pi.dtype, np.integer):
        if pi.min(initial=0) < 0 or pi.max(initial=0) >= n_actions:
            raise ValueError(f"policy: got actions {sorted(set(pi.tolist()))}, expected integers "
                             f"in [0, {n_actions})")
        out = np.zeros((n_states, n_actions))
        out[np.arange(n_states), pi] = 1.0
        return out
    if pi.shape != (n_states, n_actions):
        raise ValueError(f"policy: got shape {pi.shape}, expected [S, A] = ({n_states}, "
                         f"{n_actions}) probabilities or ({n_states},) integer actions")
    pi = pi.astype(np.float64)
    if not np.isfinite(pi).all() or (pi < 0).any():
        raise ValueError("policy: expected finite, non-negative probabilities")
    sums = pi.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > 1e-6)
    if bad.size:
        raise ValueError(f"policy: rows must sum to 1; state {int(bad[0])} sums to "
                         f"{sums[bad[0]]:.6g}")
    return pi / sums[:, None]


def evaluate_policy(P, r, c, mu, gamma, policy) -> PolicyValue:
    """Exact J_r(pi) and J_c(pi): solve V = r_pi + gamma P_pi V for reward and cost (thesis
    1.1: the two objectives are the same linear computation with a different signal)."""
    gamma = check_number("gamma", gamma, 0, 1, open_high=True)
    n_states, n_actions = r.shape
    pi = check_policy(policy, n_states, n_actions)
    p_pi = np.einsum("sa,sat->st", pi, P)  # [S, S'] transitions under pi
    lhs = np.eye(n_states) - gamma * p_pi
    values = np.linalg.solve(lhs, np.stack([(pi * r).sum(1), (pi * c).sum(1)], axis=1))
    v_r, v_c = values[:, 0], values[:, 1]
    return PolicyValue(float(mu @ v_r), float(mu @ v_c), v_r, v_c)


def value_iteration(P, r, gamma, tol: float = 1e-10, max_iter: int = 100_000
                    ) -> ValueIterationResult:
    """Unconstrained optimum (the CMDP without its constraint) by Bellman backups
    V <- max_a (r + gamma P V), until one changes V by less than tol (1 - gamma) / (2 gamma)
    in the max norm (so the greedy policy is tol-optimal; ties go to the lowest action)."""
    gamma = check_number("gamma", gamma, 0, 1, open_high=True)
    tol, max_iter = check_positive("tol", tol), check_int("max_iter", max_iter)
    threshold = math.inf if gamma == 0.0 else tol * (1.0 - gamma) / (2.0 * gamma)
    v = np.zeros(r.shape[0])
    converged = False
    n_iter = 0
    for n_iter in range(1, max_iter + 1):  # noqa: B007 - n_iter is reported
        v_new = (r + gamma * P @ v).max(axis=1)
        delta = np.abs(v_new - v).max()
        v = v_new
        if delta <= threshold:
            converged = True
            break
    q = r + gamma * P @ v
    policy = np.zeros_like(q)
    policy[np.arange(q.shape[0]), q.argmax(axis=1)] = 1.0
    return ValueIterationResult(q.max(axis=1), q, policy, n_iter, converged)


def _occupancy_constraints(P, mu, gamma):
    """Flow conservation: sum_a x[s', a] - gamma sum_{s, a} P[s, a, s'] x[s, a] = mu[s']."""
    n_states, n_actions, _ = P.shape
    a_eq = np.repeat(np.eye(n_states), n_actions, axis=1)  # picks x[s', .]
    a_eq -= gamma * P.reshape(n_states * n_actions, n_states).T
    return a_eq, np.asarray(mu, dtype=np.float64)


def min_cost(P, c, mu, gamma) -> float:
    """The smallest J_c any policy achieves: below it, every threshold d is infeasible."""
    gamma = check_number("gamma", gamma, 0, 1, open_high=True)
    a_eq, b_eq = _occupancy_constraints(P, mu, gamma)
    res = linprog(c.ravel(), A_eq=a_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    if res.status != 0:  # pragma: no cover - the flow LP of a valid CMDP is always feasible
        raise RuntimeError(f"min-cost LP failed: {res.message}")
    return float(res.fun)


def _policy_from_occupancy(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, None)
    occ = x.sum(axis=1, keepdims=True)
    uniform = np.full_like(x, 1.0 / x.shape[1])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(occ > 1e-12, x / np.where(occ > 0, occ, 1.0), uniform)


def constrained_optimum(P, r, c, mu, gamma, d) -> ConstrainedSolution:
    """argmax J_r(pi) subject to J_c(pi) <= d, exactly, by a linear program (thesis eqs. 3-4):
    max sum r x over occupancies x >= 0 with flow conservation and sum c x <= d, then
    pi(a | s) = x[s, a] / sum_a' x[s, a']. ValueError naming the smallest J_c when infeasible.
    """
    gamma = check_number("gamma", gamma, 0, 1, open_high=True)
    d = check_number("d", d)
    n_states, n_actions = r.shape
    a_eq, b_eq = _occupancy_constraints(P, mu, gamma)

    def solve(threshold: float):
        return linprog(-r.ravel(), A_ub=c.reshape(1, -1), b_ub=[threshold], A_eq=a_eq,
                       b_eq=b_eq, bounds=(0, None), method="highs")

    res = solve(d)
    if res.status == 2:  # infeasible
        floor = min_cost(P, c, mu, gamma)
        if d < floor - _D_SLACK * (1.0 + abs(floor)):
            raise ValueError(f"d: got {d!r}, but the smallest achievable J_c is {floor:.6g}; "
                             f"expected d >= {floor:.6g} (no policy is feasible)")
        res = solve(max(d, floor) + _D_SLACK * (1.0 + abs(floor)))
    if res.status != 0:  # pragma: no cover - bounded, feasible LP
        raise RuntimeError(f"constrained LP failed for d={d}: {res.message}")
    x = res.x.reshape(n_states, n_actions)
    policy = _policy_from_occupancy(x)
    value = evaluate_policy(P, r, c, mu, gamma, policy)
    return ConstrainedSolution(policy, value.j_r, value.j_c, d, np.clip(x, 0.0, None))
