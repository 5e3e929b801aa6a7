"""iCEM's options on top of the core's CEM (Pinneri et al. 2020), for the study's car.

The failure they answer: the car dithers in place although the plans it chooses, played
out, would carry it towards the goal. Consecutive decisions follow different plans; when
the elites go different ways their mean goes neither, and each decision executes the
first action of another compromise.

* ``keep_elites`` (a fraction of ``n_elites``): that many of the best sequences survive
  into the next CEM iteration's samples, and those of a decision's last iteration,
  shifted one step, into the next decision's first samples. A plan found once stays a
  candidate. K stays the budget: the kept sequences replace fresh samples.
* ``noise_beta`` (beta >= 0): the sampling noise along the horizon is coloured, with
  power spectrum 1 / f^beta (0 = white, the thesis). beta of 2-3 draws smooth
  sequences, such as a sustained turn, that white noise almost never draws.
* ``return_mode="checked"``: the final mean, scored by the model like any sample, unless
  the best sample ranks above it. The mean of elites that pass an obstacle on both sides
  goes through it; "checked" then takes the best sample instead.
"""

from __future__ import annotations

import numpy as np
import torch

from course_lib.planners import CEM, PlanInfo, RobustCEM
from course_lib.planners.cem import step_on
from course_lib.validation import check_number


class ICEM(CEM):
    """CEM with kept elites, coloured noise and the "checked" return (see the module)."""

    name = "icem"
    RETURN_MODES = ("mean", "best", "checked")

    def __init__(self, model, action_low, action_high, *, keep_elites: float = 0.0,
                 noise_beta: float = 0.0, **kwargs):
        keep = check_number("keep_elites", keep_elites, 0, 1)
        self.noise_beta = check_number("noise_beta", noise_beta, 0)
        self._kept: torch.Tensor | None = None  # the last decision's best, for the next
        super().__init__(model, action_low, action_high, **kwargs)
        self.n_keep = int(round(keep * self.n_elites))

    def reset(self) -> None:
        super().reset()
        self._kept = None

    def advance(self) -> None:
        super().advance()
        if self._kept is not None:
            self._kept = step_on(self._kept)

    def sample(self, mean: torch.Tensor, std: torch.Tensor, n: int | None = None) -> torch.Tensor:
        if self.noise_beta <= 0:
            return super().sample(mean, std, n)
        shape = (self.n_samples if n is None else n, self.horizon, self.action_dim)
        mu, sigma = mean.double(), std.double().clamp(min=1e-6)
        x = mu + sigma * self.coloured_noise(shape)
        low, high = self._low_t.double(), self._high_t.double()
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
        steps, bests, kept = [], [], None
        if self.n_keep and self._kept is not None:   # last decision's best, one step on
            kept = step_on(self._kept)
        for _ in range(self.n_iterations):
            if kept is None:
                sequences = self.sample(mean, var.sqrt())                   # [K, H, A]
            else:  # the kept sequences take the place of as many fresh samples
                fresh = self.sample(mean, var.sqrt(), self.n_samples - len(kept))
                sequences = torch.cat([fresh, kept])
            returns, costs, scores, roll = self.evaluate(state, sequences)
            order = self.objective.rank(returns, costs)
            elites = sequences[order[: self.n_elites]]                      # [n_elites, H, A]
            if self.n_keep:
                kept = elites[: self.n_keep]
            steps.append(self._step(mean, var, returns, costs, scores, order))
            bests.append((sequences[order[0]], returns[order[0]], costs[order[0]]))
            mean = self.alpha * mean + (1 - self.alpha) * elites.mean(0)
            var = self.alpha * var + (1 - self.alpha) * elites.var(0, unbiased=False)
            if float(var.max()) < self.var_threshold:
                break
        if self.return_mode == "best":
            chosen, chosen_return, chosen_cost = self.best_of(bests)
        elif self.return_mode == "checked":
            chosen, chosen_return, chosen_cost = self._checked(state, mean, self.best_of(bests))
        else:
            chosen, chosen_return, chosen_cost = mean, np.nan, np.nan
        self._previous = chosen.clone()
        self._kept = kept.clone() if kept is not None else None
        return self._info(sequences, returns, costs, scores, chosen, chosen_return,
                          chosen_cost, roll, iterations=steps)

    def _checked(self, state, mean, best):
        """The mean, scored like a sample, unless the best sample ranks above it."""
        m_return, m_cost, _, _ = self.evaluate(state, mean[None])
        pair_r = torch.stack([m_return[0], best[1]])
        pair_c = torch.stack([m_cost[0], best[2]])
        if int(self.objective.rank(pair_r, pair_c)[0]) == 0:   # ties keep the mean
            return mean, m_return[0], m_cost[0]
        return best


class RobustICEM(ICEM, RobustCEM):
    """Robust CEM's feasibility-first elites with iCEM's options."""

    name = "rce"


def needed(config) -> bool:
    """Whether a run's settings use any of iCEM's options."""
    s = config.study
    return bool(s.keep_elites or s.noise_beta or config.plan.return_mode == "checked")


def make(config, model, action_space, **kwargs) -> ICEM:
    """The run's planner with iCEM's options (``rs`` has none to take)."""
    kinds = {"cem": ICEM, "rce": RobustICEM}
    if config.plan.planner not in kinds:
        raise ValueError(f"planner: got {config.plan.planner!r}, but keep_elites, noise_beta "
                         "and return_mode='checked' are CEM options; expected cem or rce")
    return kinds[config.plan.planner](model, action_space.low, action_space.high,
                                      action_space=action_space,
                                      keep_elites=config.study.keep_elites,
                                      noise_beta=config.study.noise_beta, **kwargs)
