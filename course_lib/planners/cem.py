"""The cross-entropy method for MPC (thesis 1.5, Algorithm 2).

CEM keeps a Gaussian N(mu, diag(sigma^2)) over action sequences ``[H, A]``. Each iteration
samples K sequences from it (truncated, or clipped, to the action bounds), evaluates them
in one batched rollout, keeps the ``n_elites`` best and refits mu and sigma^2 to them,
smoothed with the previous values::

    mu     <- alpha * mu      + (1 - alpha) * mean(elites)
    sigma2 <- alpha * sigma2  + (1 - alpha) * var(elites)

It stops after ``n_iterations`` or once the largest variance falls below
``var_threshold``. Between decisions the final mean is shifted one step forward (warm
start), because the rest of the previous plan is still a good guess for the next one.

Variants plug in by overriding one method: `RobustCEM` changes how the elites are chosen
(through its objective); a subclass can change the sampling (`sample`) or the whole
decision.
"""

from __future__ import annotations

import numpy as np
import torch

from course_lib.planners.base import CEMStep, PlanInfo, Planner
from course_lib.protocols import BatchedModel
from course_lib.validation import check_choice, check_int, check_number, check_optional

SAMPLING = ("truncated", "clipped")


def step_on(sequences: torch.Tensor) -> torch.Tensor:
    """Sequences ``[N, H, A]`` one decision on: drop the first action, hold the last."""
    return torch.cat([sequences[:, 1:], sequences[:, -1:]], dim=1)


class CEM(Planner):
    """Cross-entropy method planner (thesis 1.5, Algorithm 2).

    ``n_elites`` of the K samples refit the distribution; ``alpha`` in [0, 1) is the
    smoothing weight of the old distribution; ``init_std`` (default a quarter of the
    action range) is sigma at the start of every decision; ``return_mode`` is ``"mean"``
    (first action of the final mean, the thesis) or ``"best"`` (of the best sample seen).
    """

    name = "cem"
    RETURN_MODES = ("mean", "best")

    def __init__(self, model: BatchedModel, action_low, action_high, *, horizon: int = 5,
                 n_samples: int = 100, n_elites: int = 10, n_iterations: int = 5,
                 alpha: float = 0.1, init_std: float | None = None,
                 var_threshold: float = 0.01, sampling: str = "truncated",
                 return_mode: str = "mean", warm_start: bool = True, **kwargs):
        self.n_elites = check_int("n_elites", n_elites)
        self.n_iterations = check_int("n_iterations", n_iterations)
        self.alpha = check_number("alpha", alpha, 0, 1, open_high=True)
        self.var_threshold = check_number("var_threshold", var_threshold, 0)
        self.init_std = check_optional(check_number, "init_std", init_std, 0, open_low=True)
        self.sampling = check_choice("sampling", sampling, SAMPLING)
        self.return_mode = check_choice("return_mode", return_mode, self.RETURN_MODES)
        self.warm_start = bool(warm_start)
        self._previous: torch.Tensor | None = None
        super().__init__(model, action_low, action_high, horizon=horizon,
                         n_samples=n_samples, **kwargs)
        if self.n_elites > self.n_samples:
            raise ValueError(f"n_elites: got {self.n_elites}, expected at most "
                             f"n_samples = {self.n_samples}")

    def reset(self) -> None:
        super().reset()
        self._previous = None

    def advance(self) -> None:
        """A decision passed on the stored plan: shift the warm start one step, holding
        the last action."""
        super().advance()
        if self._previous is not None:
            self._previous = step_on(self._previous[None])[0]

    def initial_distribution(self) -> tuple[torch.Tensor, torch.Tensor]:
        """mu and sigma ``[H, A]`` to start a decision: the shifted previous mean if there is
        one (warm start), else the middle of the bounds; sigma is always ``init_std``."""
        middle = (self._low_t + self._high_t) / 2
        std = self.init_std if self.init_std is not None else (self._high_t - self._low_t) / 4
        std = torch.as_tensor(std, dtype=torch.float32).expand(self.horizon, self.action_dim)
        mean = middle.expand(self.horizon, self.action_dim).clone()
        if self.warm_start and self._previous is not None:
            mean[:-1] = self._previous[1:]          # shift: a_{t+1..t+H-1} from the last plan
        return mean, std.clone()

    def sample(self, mean: torch.Tensor, std: torch.Tensor, n: int | None = None) -> torch.Tensor:
        """n (default K) sequences ``[n, H, A]`` from N(mu, sigma^2) restricted to the
        action bounds: ``"truncated"`` draws exactly from the truncated normal by inverting
        its CDF (no rejection loop); ``"clipped"`` draws from the normal and clips."""
        shape = (self.n_samples if n is None else n, self.horizon, self.action_dim)
        mu, sigma = mean.double(), std.double().clamp(min=1e-6)
        low, high = self._low_t.double(), self._high_t.double()
        if self.sampling == "clipped":
            z = torch.randn(shape, generator=self.generator, dtype=torch.float64)
            x = mu + sigma * z
        else:
            cdf_low = torch.special.ndtr((low - mu) / sigma)
            cdf_high = torch.special.ndtr((high - mu) / sigma)
            u = torch.rand(shape, generator=self.generator, dtype=torch.float64)
            p = (cdf_low + u * (cdf_high - cdf_low)).clamp(1e-12, 1 - 1e-12)
            x = mu + sigma * torch.special.ndtri(p)
        return torch.minimum(torch.maximum(x, low), high).float()

    def _plan(self, state) -> PlanInfo:
        """One decision of Algorithm 2: sample, score, refit to the elites, repeat."""
        mean, std = self.initial_distribution()
        var = std**2
        steps: list[CEMStep] = []
        bests = []                                   # (sequence, J_r, J_c) per iteration
        for _ in range(self.n_iterations):
            sequences = self.sample(mean, var.sqrt())                       # [K, H, A]
            returns, costs, scores, roll = self.evaluate(state, sequences)  # [K] each
            order = self.objective.rank(returns, costs)
            elites = sequences[order[: self.n_elites]]                      # [n_elites, H, A]
            steps.append(self._step(mean, var, returns, costs, scores, order))
            bests.append((sequences[order[0]], returns[order[0]], costs[order[0]]))
            mean = self.alpha * mean + (1 - self.alpha) * elites.mean(0)
            var = self.alpha * var + (1 - self.alpha) * elites.var(0, unbiased=False)
            if float(var.max()) < self.var_threshold:
                break
        chosen, chosen_return, chosen_cost = (self.best_of(bests) if self.return_mode == "best"
                                              else (mean, np.nan, np.nan))
        self._previous = chosen.clone()
        return self._info(sequences, returns, costs, scores, chosen, chosen_return,
                          chosen_cost, roll, iterations=steps)

    def _step(self, mean, var, returns, costs, scores, order) -> CEMStep:
        """The record of one iteration (for lessons that draw CEM at work)."""
        return CEMStep(mean=mean.numpy().copy(), std=var.sqrt().numpy().copy(),
                       returns=returns.numpy(), costs=costs.numpy(),
                       elite_score=float(scores[order[: self.n_elites]].mean()),
                       best_score=float(scores[order[0]]),
                       n_feasible=int(self.objective.feasible(costs).sum()))

    def best_of(self, bests):
        """The best under the objective of the (sequence, J_r, J_c) of each iteration."""
        top = self.objective.rank(torch.stack([b[1] for b in bests]),
                                  torch.stack([b[2] for b in bests]))[0]
        return bests[int(top)]
