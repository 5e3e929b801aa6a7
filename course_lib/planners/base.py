"""What every planner shares: checked settings, seeded sampling, one evaluation path and the
diagnostic record of a decision (thesis 1.3-1.5).

A planner sees the model only through `BatchedModel.predict` (see `rollout`), scores the
candidates with an `Objective`, and answers ``plan(state) -> (action, PlanInfo)``: the first
action of the chosen sequence, and everything a lesson needs to draw that decision.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from course_lib.planners.objective import Objective
from course_lib.planners.rollout import Rollout, as_state, rollout
from course_lib.protocols import BatchedModel
from course_lib.validation import check_int


@dataclass
class CEMStep:
    """One CEM iteration: the Gaussian it sampled from and how its samples scored."""

    mean: np.ndarray          # [H, A] sampling mean mu
    std: np.ndarray           # [H, A] sampling standard deviation (sqrt of diag Sigma)
    returns: np.ndarray       # [K] predicted J_r of the samples
    costs: np.ndarray         # [K] predicted J_c of the samples
    elite_score: float        # mean objective score of the elites
    best_score: float         # best objective score among the samples
    n_feasible: int           # samples with J_c <= d


@dataclass
class PlanInfo:
    """The diagnostic record of one decision (for plots; numpy arrays on the CPU).

    ``sequences``, ``returns``, ``costs`` and ``scores`` describe the last batch of K
    candidates; ``chosen`` is the sequence whose first action was returned, with its
    predicted J_r and J_c (NaN when it was never evaluated, as for a CEM elite mean).
    """

    planner: str
    sequences: np.ndarray     # [K, H, A]
    returns: np.ndarray       # [K]
    costs: np.ndarray         # [K]
    scores: np.ndarray        # [K]
    chosen: np.ndarray        # [H, A]
    chosen_return: float
    chosen_cost: float
    plan_ms: float = 0.0
    iterations: list[CEMStep] = field(default_factory=list)
    states: np.ndarray | None = None   # [E, K, H+1, S] predicted states, if recorded


def check_bounds(action_low, action_high, action_dim: int,
                 action_space=None) -> tuple[np.ndarray, np.ndarray]:
    """Validate the action bounds (shape ``[A]``, finite, low < high, equal to the space's)."""
    low = np.asarray(action_low, dtype=np.float64).reshape(-1)
    high = np.asarray(action_high, dtype=np.float64).reshape(-1)
    for name, b in (("action_low", low), ("action_high", high)):
        if b.shape != (action_dim,):
            raise ValueError(f"{name}: got {b.size} entries, expected {action_dim} "
                             "to match model.action_dim")
        if not np.isfinite(b).all():
            raise ValueError(f"{name}: got {b.tolist()}, expected finite bounds")
    if not (low < high).all():
        raise ValueError(f"action_low, action_high: got {low.tolist()} and {high.tolist()}, "
                         "expected low < high in every entry")
    for name, side, mine in (("low", "low", low), ("high", "high", high)):
        env = None if action_space is None else np.asarray(
            getattr(action_space, side), dtype=np.float64).reshape(-1)
        if env is not None and (env.shape != mine.shape or not np.allclose(env, mine)):
            raise ValueError(f"action_{name}: got {mine.tolist()}, expected the env's action "
                             f"space {name} {env.tolist()}")
    return low, high


def _derived(name: str, fn, start, states, learned):
    """``fn``'s values ``[E, K, H]`` for the predicted ``states`` (the learned ones when
    ``fn`` is None), checked for shape."""
    if fn is None:
        return learned
    out = fn(start, states, learned)
    if out.shape != learned.shape:
        raise ValueError(f"{name}: returned shape {tuple(out.shape)}, expected "
                         f"{tuple(learned.shape)} [E, K, H]")
    return out


class Planner(abc.ABC):
    """Base of the sampling planners: K sequences over horizon H, scored by an objective.

    ``seed`` fixes the sampling stream, so the same state and seed give the same decision.
    """

    name = "planner"

    def __init__(self, model: BatchedModel, action_low, action_high, *, horizon: int = 5,
                 n_samples: int = 100, objective: Objective | None = None, seed: int = 0,
                 action_space=None, record_states: bool = False, cost_fn=None,
                 reward_fn=None):
        if not isinstance(model, BatchedModel):
            raise ValueError(f"model: got {type(model).__name__}, expected an object with "
                             "state_dim, action_dim, n_members, device and predict()")
        self.model = model
        self.horizon = check_int("horizon", horizon)
        self.n_samples = check_int("n_samples", n_samples)
        self.low, self.high = check_bounds(action_low, action_high, model.action_dim,
                                           action_space)
        self.objective = objective if objective is not None else Objective()
        if not isinstance(self.objective, Objective):
            raise ValueError(f"objective: got {type(objective).__name__}, expected an Objective")
        self.record_states = bool(record_states)
        for name, fn in (("cost_fn", cost_fn), ("reward_fn", reward_fn)):
            if fn is not None and not callable(fn):
                raise ValueError(f"{name}: got {type(fn).__name__}, expected a callable (state "
                                 "[S], states [E, K, H+1, S], values [E, K, H]) -> [E, K, H]")
        # costs / rewards computed from the predicted states (None: the model's own)
        self.cost_fn, self.reward_fn = cost_fn, reward_fn
        self._low_t = torch.as_tensor(self.low, dtype=torch.float32)
        self._high_t = torch.as_tensor(self.high, dtype=torch.float32)
        self.generator = torch.Generator()
        self.seed(seed)

    @property
    def action_dim(self) -> int:
        return self.model.action_dim

    def seed(self, seed: int) -> None:
        """Restart the sampling stream (and forget any warm start)."""
        self.generator.manual_seed(check_int("seed", seed, minimum=0))
        self.reset()

    def reset(self) -> None:
        """Forget what the previous decision left behind (called at each episode start),
        the memory of a derived cost or reward too (one that has a ``reset``)."""
        for fn in (self.cost_fn, self.reward_fn):
            if hasattr(fn, "reset"):
                fn.reset()

    def advance(self) -> None:
        """A decision passed without a plan (the agent applied a stored action): a warm
        start moves on one step; a derived cost or reward with a memory forgets it."""
        Planner.reset(self)

    def check_action_space(self, action_space) -> None:
        """Raise ValueError unless this planner's bounds are the env's action space."""
        check_bounds(self.low, self.high, self.action_dim, action_space)

    def plan(self, state) -> tuple[np.ndarray, PlanInfo]:
        """Choose the action for ``state``: the first action of the best sequence (MPC)."""
        start = time.perf_counter()
        info = self._plan(state)
        info.plan_ms = 1000.0 * (time.perf_counter() - start)
        return info.chosen[0].astype(np.float64), info

    @abc.abstractmethod
    def _plan(self, state) -> PlanInfo:
        """One decision's work (each planner's algorithm); `plan` times it."""

    def evaluate(self, state, sequences: torch.Tensor):
        """J_r, J_c and the objective score ``[K]`` of CPU sequences ``[K, H, A]``, plus the
        rollout (one batched model call per horizon step)."""
        derived = self.cost_fn is not None or self.reward_fn is not None
        roll = rollout(self.model, state, sequences.to(self.model.device),
                       keep_states=self.record_states or derived)
        if derived:
            start = as_state(self.model, state)
            rewards = _derived("reward_fn", self.reward_fn, start, roll.states, roll.rewards)
            costs = _derived("cost_fn", self.cost_fn, start, roll.states, roll.costs)
            roll = Rollout(rewards, costs, roll.states if self.record_states else None,
                           roll.final)
        returns, costs = self.objective.totals(roll.rewards, roll.costs)
        returns, costs = returns.float().cpu(), costs.float().cpu()
        return returns, costs, self.objective.score(returns, costs), roll

    def uniform(self, n: int) -> torch.Tensor:
        """n sequences ``[n, H, A]`` drawn uniformly within the action bounds (Algorithm 1)."""
        u = torch.rand(n, self.horizon, self.action_dim, generator=self.generator)
        return self._low_t + u * (self._high_t - self._low_t)

    def _info(self, sequences, returns, costs, scores, chosen, chosen_return, chosen_cost,
              roll, iterations=None) -> PlanInfo:
        return PlanInfo(
            planner=self.name, sequences=sequences.numpy(), returns=returns.numpy(),
            costs=costs.numpy(), scores=scores.numpy(), chosen=np.asarray(chosen, np.float32),
            chosen_return=float(chosen_return), chosen_cost=float(chosen_cost),
            iterations=iterations or [],
            states=roll.states.cpu().numpy() if roll.states is not None else None)
