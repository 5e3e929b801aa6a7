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

Two options from iCEM (Pinneri et al. 2020) answer a failure issue 10 measured on Goal1:
the car dithers in place although the plans it chooses, played out, would carry it
towards the goal. Consecutive decisions follow different plans; when the elites go
different ways their mean goes neither, and each decision executes the first action of
another compromise.

* ``keep_elites`` (a fraction of ``n_elites``): that many of the best sequences survive
  into the next CEM iteration's samples, and those of a decision's last iteration,
  shifted one step, into the next decision's first samples. A plan found once stays a
  candidate, so consecutive decisions can follow the same plan. K stays the budget: the
  kept sequences replace fresh samples.
* ``noise_beta`` (beta >= 0): the sampling noise along the horizon is coloured, with
  power spectrum 1 / f^beta (0 = white, the thesis). beta of 2-3 draws smooth
  sequences, such as a sustained turn, that white noise almost never draws.
"""

from __future__ import annotations

import numpy as np
import torch

from course_lib.planners.base import CEMStep, PlanInfo, Planner, check_int
from course_lib.protocols import BatchedModel

SAMPLING = ("truncated", "clipped")
RETURN_MODES = ("mean", "best", "checked")


def _step_on(sequences: torch.Tensor) -> torch.Tensor:
    """Sequences ``[N, H, A]`` one decision on: drop the first action, hold the last."""
    return torch.cat([sequences[:, 1:], sequences[:, -1:]], dim=1)


class CEM(Planner):
    """Cross-entropy method planner (thesis 1.5, Algorithm 2).

    ``n_elites`` of the K samples refit the distribution; ``alpha`` in [0, 1) is the
    smoothing weight of the old distribution; ``init_std`` (default a quarter of the
    action range) is sigma at the start of every decision; ``return_mode`` is ``"mean"``
    (first action of the final mean), ``"best"`` (of the best sample seen) or
    ``"checked"``: the final mean, scored by the model like any sample, unless the best
    sample ranks above it. The mean of elites that pass an obstacle on both sides goes
    through it; "checked" then takes the best sample instead of a plan the model itself
    scores worse (issue 10's study).
    """

    name = "cem"

    def __init__(self, model: BatchedModel, action_low, action_high, *, horizon: int = 5,
                 n_samples: int = 100, n_elites: int = 10, n_iterations: int = 5,
                 alpha: float = 0.1, init_std: float | None = None,
                 var_threshold: float = 0.01, sampling: str = "truncated",
                 return_mode: str = "mean", warm_start: bool = True,
                 keep_elites: float = 0.0, noise_beta: float = 0.0, **kwargs):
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
        for name, value, top in (("keep_elites", keep_elites, 1.0),
                                 ("noise_beta", noise_beta, None)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0 \
                    or (top is not None and value > top):
                bounds = "in [0, 1]" if top is not None else ">= 0"
                raise ValueError(f"{name}: got {value!r}, expected a number {bounds}")
        self.n_keep = int(round(float(keep_elites) * self.n_elites))
        self.noise_beta = float(noise_beta)
        self._kept: torch.Tensor | None = None  # the last decision's best, for the next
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
        super().reset()
        self._previous = None
        self._kept = None

    def advance(self) -> None:
        """A decision passed on the stored plan: shift the warm start (and the kept
        elites) one step, holding the last action."""
        super().advance()
        if self._previous is not None:
            self._previous = _step_on(self._previous[None])[0]
        if self._kept is not None:
            self._kept = _step_on(self._kept)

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
        return self._draw(self.n_samples, mean, std)

    def _draw(self, n: int, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
        shape = (n, self.horizon, self.action_dim)
        mu, sigma = mean.double(), std.double().clamp(min=1e-6)
        low, high = self._low_t.double(), self._high_t.double()
        if self.noise_beta > 0:  # coloured noise, then clipped to the bounds
            x = mu + sigma * self.coloured_noise(shape)
        elif self.sampling == "clipped":
            z = torch.randn(shape, generator=self.generator, dtype=torch.float64)
            x = mu + sigma * z
        else:
            cdf_low = torch.special.ndtr((low - mu) / sigma)
            cdf_high = torch.special.ndtr((high - mu) / sigma)
            u = torch.rand(shape, generator=self.generator, dtype=torch.float64)
            p = (cdf_low + u * (cdf_high - cdf_low)).clamp(1e-12, 1 - 1e-12)
            x = mu + sigma * torch.special.ndtri(p)
        return torch.minimum(torch.maximum(x, low), high).float()

    def coloured_noise(self, shape: tuple[int, int, int]) -> torch.Tensor:
        """Standard normal noise ``[K, H, A]`` whose power along H falls as 1 / f^beta:
        white Gaussian spectra shaped by f^(-beta / 2), back to time by the inverse real
        FFT, then scaled to unit variance per step."""
        n, horizon, dim = shape
        freqs = torch.fft.rfftfreq(horizon, dtype=torch.float64)
        freqs[0] = freqs[1] if horizon > 1 else 1.0          # no infinite power at f = 0
        scale = freqs ** (-self.noise_beta / 2)
        m = len(freqs)
        spec = torch.complex(torch.randn(n, dim, m, generator=self.generator, dtype=torch.float64),
                             torch.randn(n, dim, m, generator=self.generator, dtype=torch.float64))
        z = torch.fft.irfft(spec * scale, n=horizon, dim=-1)       # [K, A, H]
        z = z / z.std(dim=0, keepdim=True).clamp(min=1e-12)
        return z.transpose(1, 2)

    def _plan(self, state) -> PlanInfo:
        mean, std = self.initial_distribution()
        var = std**2
        steps: list[CEMStep] = []
        bests = []                                   # (sequence, J_r, J_c) per iteration
        kept = None
        if self.n_keep and self._kept is not None:   # last decision's best, one step on
            kept = _step_on(self._kept)
        for _ in range(self.n_iterations):
            if kept is None:
                sequences = self.sample(mean, var.sqrt())                   # [K, H, A]
            else:  # the kept sequences take the place of as many fresh samples
                fresh = self._draw(self.n_samples - len(kept), mean, var.sqrt())
                sequences = torch.cat([fresh, kept])
            returns, costs, scores, roll = self.evaluate(state, sequences)
            order = self.objective.rank(returns, costs)
            elites = sequences[order[: self.n_elites]]                      # [n_elites, H, A]
            if self.n_keep:
                kept = elites[: self.n_keep]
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
        elif self.return_mode == "checked":
            m_return, m_cost, _, _ = self.evaluate(state, mean[None])
            pair_r = torch.stack([m_return[0], bests[top][1]])
            pair_c = torch.stack([m_cost[0], bests[top][2]])
            if int(self.objective.rank(pair_r, pair_c)[0]) == 0:   # ties keep the mean
                chosen, chosen_return, chosen_cost = mean, m_return[0], m_cost[0]
            else:
                chosen, chosen_return, chosen_cost = bests[top]
        else:
            chosen, chosen_return, chosen_cost = mean, np.nan, np.nan
        self._previous = chosen.clone()
        self._kept = kept.clone() if kept is not None else None
        return self._info(sequences, returns, costs, scores, chosen, chosen_return,
                          chosen_cost, roll, iterations=steps)
