"""Sampling planners for MPC over a learned model (thesis 1.3-1.5).

Every planner meets the model only through one batched ``predict`` call per horizon step
(`rollout`), scores the candidates with one explicit `Objective`, and answers
``plan(state) -> (action, PlanInfo)``::

    from course_lib.planners import RandomShooting, Objective
    planner = RandomShooting(model, env.action_space.low, env.action_space.high,
                             horizon=5, n_samples=100, objective=Objective(cost_penalty=1.0))
    action, info = planner.plan(obs)        # info.returns, info.costs: [K]; info.chosen: [H, A]

``RandomShooting`` is Algorithm 1, ``CEM`` Algorithm 2, ``RobustCEM`` CEM with
feasibility-first elites and worst-case ensemble cost (Liu et al. 2020); `make_planner`
builds one by its short name. ``cost_fn`` / ``reward_fn`` replace the model's costs or
rewards by ones computed from the predicted states (an extension point).
"""

from __future__ import annotations

from course_lib.planners.base import CEMStep, PlanInfo, Planner, check_bounds
from course_lib.planners.cem import CEM
from course_lib.planners.objective import RULES, Objective
from course_lib.planners.random_shooting import RandomShooting
from course_lib.planners.robust_cem import RobustCEM
from course_lib.planners.rollout import Rollout, rollout

PLANNERS = {"rs": RandomShooting, "cem": CEM, "rce": RobustCEM}


def make_planner(name: str, model, action_space, **kwargs) -> Planner:
    """Build the planner ``name`` (``rs``, ``cem`` or ``rce``) for an env's action space."""
    if name not in PLANNERS:
        raise ValueError(f"planner: got {name!r}, expected one of {sorted(PLANNERS)}")
    return PLANNERS[name](model, action_space.low, action_space.high,
                          action_space=action_space, **kwargs)


__all__ = ["CEM", "PLANNERS", "RULES", "CEMStep", "Objective", "PlanInfo", "Planner",
           "RandomShooting", "RobustCEM", "Rollout", "check_bounds", "make_planner", "rollout"]
