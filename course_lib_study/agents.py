"""The study's two agent levers, as subclasses of the core's agents.

* `HeldRandomAgent`: each uniform action held for ``hold`` decisions. Uniform noise drawn
  afresh every step averages out, so a randomly driven car hardly moves; held actions
  reach the speeds a planner drives at, so the model sees them before it plans with them.
* `ReplanningAgent`: the first ``replan_every`` actions of each plan applied before
  planning again (the planner's warm start moves on with them): a car then follows one
  plan for n decisions instead of switching between equally good ones at every decision,
  for 1/n of the planning time.

With ``hold=1`` and ``replan_every=1`` each is the core's agent, draw for draw.
"""

from __future__ import annotations

import numpy as np

from course_lib.mpc import MPCAgent, RandomAgent
from course_lib.validation import check_int


class HeldRandomAgent(RandomAgent):
    """Uniform random actions, each held for ``hold`` decisions."""

    def __init__(self, action_space, seed: int = 0, hold: int = 1):
        super().__init__(action_space, seed)
        self.hold = check_int("hold", hold)
        self._action, self._left = None, 0

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._action, self._left = None, 0

    def act(self, obs) -> np.ndarray:
        if self._left == 0:
            self._action, self._left = super().act(obs), self.hold
        self._left -= 1
        return self._action.copy()


class ReplanningAgent(MPCAgent):
    """MPC that follows each plan for ``replan_every`` decisions."""

    def __init__(self, planner, action_space=None, replan_every: int = 1):
        super().__init__(planner, action_space)
        self.replan_every = check_int("replan_every", replan_every)
        if self.replan_every > planner.horizon:
            raise ValueError(f"replan_every: got {replan_every}, expected at most the "
                             f"horizon {planner.horizon}")
        self._queue: list[np.ndarray] = []

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._queue = []

    def act(self, obs) -> np.ndarray:
        """The next unused action of the current plan, or a new plan's first."""
        if self._queue:
            self.planner.advance()
            return self._queue.pop(0)
        action = super().act(obs)
        chosen = self.last_info.chosen
        self._queue = [chosen[j].astype(np.float64) for j in range(1, self.replan_every)]
        return action
