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
"""

from __future__ import annotations

import numpy as np
import torch

from course_lib.planners.base import CEMStep, PlanInfo, Planner, check_int
from course_lib.protocols import BatchedModel

SAMPLING = ("truncated", "clipped")
RETURN_MODES = ("mean", "best")


class CEM(Planner):
    """Cross-entropy method planner (thesis 1.5, Algorithm 2).

    ``n_elites`` of the K samples refit the distribution; ``alpha`` in [0, 1) is the
    smoothing weight of the old distribution; ``init_std`` (default a quarter of the
    action range) is sigma at the start of every decision; ``return_mode`` is ``"mean"``
    (first action of the final mean) or ``"best"`` (of the best sample seen).
    """

    name = "cem"

    def __init__(self, model: BatchedModel, action_low, action_high, *, horizon: int = 5,
                 n_samples: int = 100, n_elites: int = 10, n_iterations: int = 5,
                 alpha: float = 0.1, init_std: float | None = None,
                 var_threshold: float = 0.01, sampling: str = "truncated",
                 return_mode: str = "mean", warm_start: bool = True, **kwargs):
        self.n_elites = check_int("n_elites", n_elites)
        self.n_iterations = check_int("n_iterations", n_iterations)
        if not isinstance(alpha, (int, float)) or isinstance(alpha, bool) or not 0 <= alpha < 1:
            raise ValueError(f"alpha: got {alpha!r}, expected a number in [0, 1)")
        if not isinstance(var_threshold, (int, float)) or var_threshold < 0:
            raise ValueError(f"var_threshold: got {var_threshold!r}, expected a number >= 0")
        if init_std is not None and (not isinstance(init_std, (int, float)) or init_std <= 0):
            raise ValueError(f"init_std: got {init_std!r}, expected a positive number or None")
        if sampling not in SAMPLING:
            raise ValueError(f"sampling: got {sampling!r}, expected one of {SAMPLING}")
        if return_mode not in RETURN_MODES:
            raise ValueError(f"return_mode: got {return_mode!r}, expected one of {RETURN_MODES}")
        self.alpha, self.var_threshold = float(alpha), float(var_threshold)
        self.init_std, self.sampling, self.return_mode = init_std, sampling, return_mode
        self.warm_start = bool(warm_start)
        self._previous: torch.Tensor | None = None
        super().__init__(model, action_low, action_high, horizon=horizon,
                         n_samples=n_samples, **kwargs)
        if self.n_elites > self.n_samples:
            raise ValueError(f"n_elites: got {self.n_elites}, expected at most "
                             f"n_samples = {self.n_samples}")

    def reset(self) -> None:
        self._previous = None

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

    def sample(self, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
        """K sequences ``[K, H, A]`` from N(mu, sigma^2) restricted to the action bounds.

        ``"truncated"`` draws exactly from the truncated normal by inverting its CDF (no
        rejection loop); ``"clipped"`` draws from the normal and clips to the bounds.
        """
        shape = (self.n_samples, self.horizon, self.action_dim)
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
        mean, std = self.initial_distribution()
        var = std**2
        steps: list[CEMStep] = []
        bests = []                                   # (sequence, J_r, J_c) per iteration
        for _ in range(self.n_iterations):
            sequences = self.sample(mean, var.sqrt())                       # [K, H, A]
            returns, costs, scores, roll = self.evaluate(state, sequences)
            order = self.objective.rank(returns, costs)
            elites = sequences[order[: self.n_elites]]                      # [n_elites, H, A]
            steps.append(CEMStep(
                mean=mean.numpy().copy(), std=var.sqrt().numpy().copy(),
                returns=returns.numpy(), costs=costs.numpy(),
                elite_score=float(scores[order[: self.n_elites]].mean()),
                best_score=float(scores[order[0]]),
                n_feasible=int(self.objective.feasible(costs).sum())))
            bests.append((sequences[order[0]], returns[order[0]], costs[order[0]]))
            mean = self.alpha * mean + (1 - self.alpha) * elites.mean(0)
            var = self.alpha * var + (1 - self.alpha) * elites.var(0, unbiased=False)
            if float(var.max()) < self.var_threshold:
                break
        best_returns = torch.stack([b[1] for b in bests])
        best_costs = torch.stack([b[2] for b in bests])
        top = int(self.objective.rank(best_returns, best_costs)[0])
        if self.return_mode == "best":
            chosen, chosen_return, chosen_cost = bests[top]
        else:
            chosen, chosen_return, chosen_cost = mean, np.nan, np.nan
        self._previous = chosen.clone()
        return self._info(sequences, returns, costs, scores, chosen, chosen_return,
                          chosen_cost, roll, iterations=steps)
