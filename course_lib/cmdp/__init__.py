"""Constrained MDPs (thesis 1.1): the step contract, returns, and a tabular grid CMDP with
exact solvers (value iteration, policy evaluation, the constrained optimum by LP)."""

from course_lib.cmdp.base import CMDPEnv, GymnasiumAdapter, check_action
from course_lib.cmdp.returns import (
    discounted_return,
    discounted_returns,
    episodic_cost,
    episodic_costs,
    is_feasible,
    rewards_to_go,
)
from course_lib.cmdp.solvers import (
    ConstrainedSolution,
    PolicyValue,
    ValueIterationResult,
    check_policy,
    constrained_optimum,
    evaluate_policy,
    min_cost,
    value_iteration,
)
from course_lib.cmdp.tabular import ACTION_DELTAS, ACTION_NAMES, DEFAULT_LAYOUT, GridCMDP

__all__ = [
    "ACTION_DELTAS", "ACTION_NAMES", "DEFAULT_LAYOUT", "CMDPEnv", "ConstrainedSolution",
    "GridCMDP", "GymnasiumAdapter", "PolicyValue", "ValueIterationResult", "check_action",
    "check_policy", "constrained_optimum", "discounted_return", "discounted_returns",
    "episodic_cost", "episodic_costs", "evaluate_policy", "is_feasible", "min_cost",
    "rewards_to_go", "value_iteration",
]
