"""What a planner optimises: one explicit objective shared by every planner (thesis 1.3.1).

A candidate action sequence a_{t:t+H} is scored from the rewards and costs the model
predicts along it::

    J_r = sum_j gamma^j r_{t+j}          (predicted return, optional discount gamma)
    J_c = sum_j c_{t+j}                  (predicted cumulative cost, never discounted)
    score = J_r - lambda * J_c           (rule "penalty", penalty lambda)

The safety cost is left undiscounted on purpose: the CMDP constraint J_c <= d is on the
plain episodic sum, and discounting it would make a hazard a few steps away look cheaper
than it is.

Three ranking rules cover what the course compares:

* ``"penalty"``: highest ``J_r - lambda * J_c`` (``cost_penalty=0`` ignores safety).
* ``"lowest_cost"``: the thesis's other choice in Algorithm 1, the sequence with the lowest
  J_c; among equally safe ones the highest J_r wins.
* ``"feasibility"``: feasibility first (Liu et al. 2020, robust CEM): sequences with
  J_c <= d (threshold d) rank above all others, by J_r; the rest rank by how little they
  violate, J_c - d. ``"lowest_cost"`` is this rule with d = 0.

Predicted costs are clipped at 0 before they are summed (``clip_costs``): a CMDP cost is
never negative, and a regression head that extrapolates below 0 would otherwise hand the
planner a bonus for going where the model knows least.

With an ensemble of E members the totals are computed per member and then reduced:
J_r by the mean over members, J_c by the mean or, with ``worst_case=True``, the maximum
(the pessimistic member decides whether a plan is safe). ``disagreement = beta > 0`` adds
beta times the members' standard deviation of J_c: a plan the members disagree about
counts as costlier than their mean says (beta = 1 is about "mean plus one sigma").
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from course_lib.validation import check_bool, check_choice, check_number

RULES = ("penalty", "lowest_cost", "feasibility")


@dataclass(frozen=True)
class Objective:
    """Score and rank action sequences from predicted rewards and costs (thesis 1.3.1, 1.4).

    ``discount`` is gamma in (0, 1]; ``cost_penalty`` is lambda >= 0 (rule ``"penalty"``);
    ``cost_threshold`` is d >= 0 (rule ``"feasibility"``); ``worst_case`` takes the
    largest cost over ensemble members instead of their mean; ``clip_costs`` treats
    negative predicted costs as 0; ``disagreement`` (beta >= 0) adds beta times the
    members' spread of J_c.
    """

    rule: str = "penalty"
    discount: float = 1.0
    cost_penalty: float = 1.0
    cost_threshold: float = 0.0
    worst_case: bool = False
    clip_costs: bool = True
    disagreement: float = 0.0

    def __post_init__(self) -> None:
        check_choice("rule", self.rule, RULES)
        check_number("discount", self.discount, 0, 1, open_low=True)
        for name in ("cost_penalty", "cost_threshold", "disagreement"):
            check_number(name, getattr(self, name), 0)
        check_bool("worst_case", self.worst_case)
        check_bool("clip_costs", self.clip_costs)

    def totals(self, rewards: torch.Tensor, costs: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reduce per-step predictions ``[E, K, H]`` to J_r and J_c per sequence, each ``[K]``."""
        if rewards.ndim != 3 or rewards.shape != costs.shape:
            raise ValueError(f"rewards, costs: got shapes {tuple(rewards.shape)} and "
                             f"{tuple(costs.shape)}, expected equal shapes [E, K, H]")
        horizon = rewards.shape[-1]
        weights = self.discount ** torch.arange(horizon, dtype=rewards.dtype, device=rewards.device)
        member_returns = (rewards * weights).sum(-1)          # [E, K]
        if self.clip_costs:
            costs = costs.clamp(min=0.0)
        member_costs = costs.sum(-1)                          # [E, K]
        returns = member_returns.mean(0)
        total_costs = member_costs.amax(0) if self.worst_case else member_costs.mean(0)
        if self.disagreement > 0 and member_costs.shape[0] > 1:
            total_costs = total_costs + self.disagreement * member_costs.std(0, unbiased=False)
        return returns, total_costs

    def score(self, returns: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        """One number per sequence, higher is better, consistent with `rank` for "penalty".

        For the two lexicographic rules the score is ``-J_c`` (``"lowest_cost"``) or
        ``-max(J_c - d, 0)`` (``"feasibility"``): what a plot of "how good" should show.
        """
        if self.rule == "penalty":
            return returns - self.cost_penalty * costs
        return -self._violation(costs)

    def rank(self, returns: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        """Indices of the K sequences, best first (used for the best sample and the elites)."""
        if self.rule == "penalty":
            return torch.argsort(self.score(returns, costs), descending=True, stable=True)
        # Lexicographic: first by violation (ascending), ties by return (descending).
        by_return = torch.argsort(returns, descending=True, stable=True)
        by_violation = torch.argsort(self._violation(costs)[by_return], stable=True)
        return by_return[by_violation]

    def feasible(self, costs: torch.Tensor) -> torch.Tensor:
        """Mask of sequences with J_c <= d (d = 0 for ``lowest_cost``), for diagnostics."""
        return self._violation(costs) <= 0

    def _violation(self, costs: torch.Tensor) -> torch.Tensor:
        threshold = 0.0 if self.rule == "lowest_cost" else self.cost_threshold
        return torch.clamp(costs - threshold, min=0.0)
