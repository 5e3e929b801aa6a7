"""Robust CEM: feasibility first, worst case over the ensemble (Liu et al. 2020; thesis 1.5
and the ensemble of 4.2).

The elites are chosen among the sequences whose predicted cumulative cost J_c is within
the threshold d, best return first; only when fewer than ``n_elites`` qualify are the
least-violating sequences added. With an ensemble, J_c is the worst member's, so a plan
counts as safe only if every member agrees. The returned sequence is the best sample
seen, so whenever some sample was predicted safe, the executed plan is one of them.
"""

from __future__ import annotations

from dataclasses import replace

from course_lib.planners.cem import CEM
from course_lib.planners.objective import Objective
from course_lib.protocols import BatchedModel


class RobustCEM(CEM):
    """CEM with feasibility-first elites and worst-case ensemble cost (Liu et al. 2020).

    ``cost_threshold`` is d, the largest predicted J_c over the horizon that counts as
    safe; ``worst_case`` takes the maximum J_c over ensemble members. An ``objective``
    may be passed for its discount; its rule and threshold are replaced by these.
    """

    name = "rce"

    def __init__(self, model: BatchedModel, action_low, action_high, *,
                 cost_threshold: float = 0.0, worst_case: bool = True,
                 objective: Objective | None = None, return_mode: str = "best", **kwargs):
        base = objective if objective is not None else Objective()
        if not isinstance(base, Objective):
            raise ValueError(f"objective: got {type(objective).__name__}, expected an Objective")
        robust = replace(base, rule="feasibility", cost_threshold=cost_threshold,
                         worst_case=bool(worst_case))
        super().__init__(model, action_low, action_high, objective=robust,
                         return_mode=return_mode, **kwargs)
