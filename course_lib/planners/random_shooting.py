"""Random shooting, the thesis's planner (thesis 1.4, Algorithm 1)."""

from __future__ import annotations

from course_lib.planners.base import PlanInfo, Planner


class RandomShooting(Planner):
    """Draw K uniform sequences over horizon H, evaluate them all through the model in one
    batched rollout, and keep the best under the objective (thesis 1.4, Algorithm 1).

    Nothing carries over between decisions: each step is planned from scratch, which is
    what makes the method simple, and what lets more samples K reduce its sub-optimality.
    """

    name = "rs"

    def _plan(self, state) -> PlanInfo:
        sequences = self.uniform(self.n_samples)                    # [K, H, A]
        returns, costs, scores, roll = self.evaluate(state, sequences)
        assert returns.shape == costs.shape == (self.n_samples,)
        best = int(self.objective.rank(returns, costs)[0])
        return self._info(sequences, returns, costs, scores, sequences[best],
                          returns[best], costs[best], roll)
