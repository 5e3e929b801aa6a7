"""Safe / critical / unsafe labels of continuous states by looking ahead (thesis 1.6).

A continuous env has no P to read, so the labels are estimated: from the state, hold each
of a fixed set of candidate actions (`grid_candidates`, `sampled_candidates`) for a
lookahead of k steps, see whether the robot enters a hazard (cost > 0), and apply the rule
of `course_lib.safety.labels`. The same set serves every state, so labels are comparable;
the open-loop test is cheap but can call a state unsafe that a cleverer action sequence
would escape (more candidates or a shorter lookahead shrink that error).

Two sources share one interface (``lookahead``, ``in_hazard``, ``first_safe_successor``,
``action_dim``): `SimulatorSource`, the env itself (an oracle: ``restore`` also rewinds a
noisy env's random stream, so the lookahead sees the noise the next real step will draw),
and `ModelSource`, a learned `BatchedModel` (all B x C rollouts in one batched predict per
step; for an ensemble, the hit probability is the share of members whose rollout hits).
"""

from __future__ import annotations

import itertools
import numbers
from typing import NamedTuple

import numpy as np
import torch

from course_lib.safety.hazard_tests import env_hazard_test
from course_lib.safety.labels import Label, check_epsilon, check_lookahead, labels_from_hits
from course_lib.validation import check_int, check_number


class Lookahead(NamedTuple):
    """What holding each candidate did, ``[B, C]``: hit probability and expected steps with
    cost (with ``count_steps=False`` a rollout stops at its first hit: 1 for a hit, else 0)."""

    hit_prob: np.ndarray
    cost_steps: np.ndarray


class LabelResult(NamedTuple):
    """Labels ``[B]`` (`Label` values) with the evidence: hit_prob, cost_steps ``[B, C]``
    and in_hazard ``[B]``."""

    labels: np.ndarray
    hit_prob: np.ndarray
    cost_steps: np.ndarray
    in_hazard: np.ndarray


# ----------------------------------------------------------------------- candidate actions
def _box(low, high) -> tuple[np.ndarray, np.ndarray]:
    low = np.asarray(low, dtype=np.float64).reshape(-1)
    high = np.asarray(high, dtype=np.float64).reshape(-1)
    ok = low.shape == high.shape and low.size > 0 and np.isfinite([*low, *high]).all()
    if not ok or (low > high).any():
        raise ValueError(f"low, high: got {low.tolist()} and {high.tolist()}, expected finite "
                         "bounds of the same length with low <= high")
    return low, high


def grid_candidates(low=(-1.0, -1.0), high=(1.0, 1.0), per_dim: int = 3) -> np.ndarray:
    """A regular grid of ``per_dim`` values per action entry, ``[per_dim ** A, A]``: 3 over
    [-1, 1]^2 gives the 9 actions {-1, 0, 1}^2 (for the Car: forward, reverse, spins, let go)."""
    low, high = _box(low, high)
    per_dim = check_int("per_dim", per_dim)
    axes = [np.linspace(lo, hi, per_dim) if per_dim > 1 else np.array([(lo + hi) / 2])
            for lo, hi in zip(low, high, strict=True)]
    return np.array(list(itertools.product(*axes)), dtype=np.float64)


def sampled_candidates(n: int, low=(-1.0, -1.0), high=(1.0, 1.0), seed: int = 0) -> np.ndarray:
    """``n`` candidate actions drawn uniformly from the box with a seeded generator: ``[n, A]``."""
    low, high = _box(low, high)
    n = check_int("n", n)  # the number of candidates
    return np.random.default_rng(seed).uniform(low, high, size=(n, low.size))


def check_candidates(candidates, action_dim: int) -> np.ndarray:
    """The candidate set as ``[C, A]`` float64 with C >= 1, else ValueError naming it."""
    try:
        c = np.asarray(candidates, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"candidates: could not be read as numbers ({candidates!r})") from err
    if c.ndim == 1 and c.size == action_dim:
        c = c.reshape(1, action_dim)
    if c.ndim != 2 or c.shape[1] != action_dim or c.shape[0] == 0:
        raise ValueError(f"candidates: got shape {c.shape}, expected a non-empty [C, "
                         f"{action_dim}] set of actions")
    if not np.isfinite(c).all():
        raise ValueError("candidates: contains NaN or inf; expected finite actions")
    return c


# ------------------------------------------------------------------------- the simulator
class SimulatorSource:
    """The env as a source of labels: snapshot, simulate each candidate, restore. A state is
    None (the env's current one), a snapshot, or (with ``set_state``) ``[S]`` / ``[B, S]``;
    ``in_hazard``: ``"auto"`` (`env_hazard_test`), None, or a callable ``env -> bool``."""

    uses_env_state = True  # a shield passes None: the env's own state is the truth

    def __init__(self, env, in_hazard="auto"):
        for name in ("step", "snapshot", "restore"):
            if not callable(getattr(env, name, None)):
                raise ValueError(f"env: {type(env).__name__} has no {name}(); expected a "
                                 "6-tuple CMDP env with snapshot() and restore()")
        self.env = env
        self.action_dim = int(np.prod(env.action_space.shape))
        self._hazard = env_hazard_test(env) if isinstance(in_hazard, str) and \
            in_hazard == "auto" else in_hazard
        if self._hazard is not None and not callable(self._hazard):
            raise ValueError(f"in_hazard: got {in_hazard!r}, expected 'auto', None or a "
                             "callable env -> bool")

    def _entries(self, states) -> list:
        if states is None:
            return [None]
        if isinstance(states, (list, tuple)) and states and \
                all(isinstance(v, numbers.Real) for v in states):
            states = np.asarray(states, dtype=np.float64)
        if isinstance(states, np.ndarray):
            width = int(np.prod(self.env.observation_space.shape))
            arr = states.reshape(1, -1) if states.ndim == 1 else states
            if arr.ndim != 2 or arr.shape[1] != width:
                raise ValueError(f"state: got shape {states.shape}, expected [{width}] or "
                                 f"[B, {width}] (the env's state width)")
            if not callable(getattr(self.env, "set_state", None)):
                raise ValueError(f"state: {type(self.env).__name__} has no set_state(); pass "
                                 "None (the current state) or a snapshot instead")
            return list(arr)
        return list(states) if isinstance(states, (list, tuple)) else [states]

    def _enter(self, entry, home) -> None:
        """Put the env at an entry: the current state (None), a state vector or a snapshot."""
        self.env.restore(home if entry is None or isinstance(entry, np.ndarray) else entry)
        if isinstance(entry, np.ndarray):
            self.env.set_state(entry)

    def _hold(self, action: np.ndarray, k: int, stop_at_hit: bool) -> int:
        """Step ``action`` k times from the env's state; the number of steps with cost."""
        hits = 0
        for _ in range(k):
            _, _, cost, terminated, truncated, _ = self.env.step(action)
            hits += int(cost > 0)
            if (cost > 0 and stop_at_hit) or terminated or truncated:
                break
        return hits

    def lookahead(self, states, candidates, lookahead: int, count_steps: bool = True
                  ) -> Lookahead:
        """Hold every candidate for ``lookahead`` steps from every state; env restored after."""
        k = check_lookahead(lookahead)
        cands = check_candidates(candidates, self.action_dim)
        entries = self._entries(states)
        home = self.env.snapshot()
        steps = np.zeros((len(entries), len(cands)))
        try:
            for b, entry in enumerate(entries):
                self._enter(entry, home)
                start = self.env.snapshot()
                for c, action in enumerate(cands):
                    self.env.restore(start)
                    steps[b, c] = self._hold(action, k, stop_at_hit=not count_steps)
        finally:
            self.env.restore(home)
        return Lookahead((steps > 0).astype(np.float64), steps)

    def in_hazard(self, states) -> np.ndarray | None:
        """``[B]`` bool: each state already in a hazard (None without a hazard test)."""
        if self._hazard is None:
            return None
        entries, home = self._entries(states), self.env.snapshot()
        try:
            out = []
            for entry in entries:
                self._enter(entry, home)
                out.append(bool(self._hazard(self.env)))
        finally:
            self.env.restore(home)
        return np.array(out, dtype=bool)

    def first_safe_successor(self, state, proposals, candidates, lookahead: int,
                             epsilon: float = 0.0) -> int | None:
        """Index of the first proposal whose next state is safe, or None (for the shield): a
        proposal fails when its own step costs or any candidate hits from where it leads, so
        safe regions cost 1 + C * k steps per proposal and dangerous ones much less."""
        k, eps = check_lookahead(lookahead), check_epsilon(epsilon)
        props = check_candidates(proposals, self.action_dim)
        cands = check_candidates(candidates, self.action_dim)
        if eps >= 1.0:
            return None  # with epsilon = 1 every state is unsafe
        home = self.env.snapshot()
        try:
            (entry,) = self._entries(state)
            self._enter(entry, home)
            start = self.env.snapshot()
            for m, action in enumerate(props):
                self.env.restore(start)
                _, _, cost, terminated, truncated, _ = self.env.step(action)
                if cost > 0 or (self._hazard is not None and self._hazard(self.env)):
                    continue
                if terminated or truncated:
                    return m  # the episode ends there: nothing more can happen
                after = self.env.snapshot()
                for cand in cands:
                    self.env.restore(after)
                    if self._hold(cand, k, stop_at_hit=True):
                        break
                else:
                    return m
            return None
        finally:
            self.env.restore(home)


# ---------------------------------------------------------------------------- the model
class ModelSource:
    """A learned `BatchedModel` as a source of labels: a predicted cost above
    ``cost_threshold`` is a hit (0.5 suits 0/1 costs, regressed or classified).
    ``in_hazard``: None or a callable ``states [B, S] (numpy) -> [B] bool``."""

    uses_env_state = False  # the state is the observation vector

    def __init__(self, model, in_hazard=None, cost_threshold: float = 0.5):
        for name in ("predict", "state_dim", "action_dim", "n_members", "device"):
            if not hasattr(model, name):
                raise ValueError(f"model: {type(model).__name__} lacks {name!r}; expected a "
                                 "course_lib.protocols.BatchedModel")
        if in_hazard is not None and not callable(in_hazard):
            raise ValueError(f"in_hazard: got {in_hazard!r}, expected None or a callable")
        self.model, self._hazard = model, in_hazard
        self.cost_threshold = check_number("cost_threshold", cost_threshold)
        self.action_dim = int(model.action_dim)

    def _states(self, states) -> torch.Tensor:
        s = states.detach().cpu().numpy() if torch.is_tensor(states) else states
        s = np.asarray(s, dtype=np.float32)
        width = int(self.model.state_dim)
        arr = s.reshape(1, -1) if s.ndim == 1 else s
        if arr.ndim != 2 or arr.shape[1] != width:
            raise ValueError(f"state: got shape {s.shape}, expected [{width}] or [B, {width}] "
                             "(model.state_dim)")
        if not np.isfinite(arr).all():
            raise ValueError("state: contains NaN or inf; expected finite numbers")
        return torch.from_numpy(arr).to(self.model.device)

    def _step(self, states: torch.Tensor, actions: torch.Tensor):
        """One predict: states ``[E, N, S]``, actions ``[N, A]`` -> ``[E, N, S]``, ``[E, N]``."""
        n_members, n = states.shape[0], states.shape[1]
        if n_members == 1:
            pred = self.model.predict(states[0], actions)                   # [N, S], [N]
            return pred.next_states.reshape(1, n, -1), pred.costs.reshape(1, n)
        pred = self.model.predict(states, actions.expand(n_members, -1, -1))  # [E, N, ...]
        return pred.next_states, pred.costs.reshape(n_members, n)

    @torch.no_grad()
    def _hold(self, starts: torch.Tensor, actions: torch.Tensor, k: int) -> torch.Tensor:
        """Cost steps ``[E, N]`` of holding ``actions [N, A]`` from ``starts [E, N, S]``."""
        steps = torch.zeros(starts.shape[:2], device=starts.device)
        s = starts
        for _ in range(k):  # one batched predict per lookahead step
            s, c = self._step(s, actions)
            steps += (c > self.cost_threshold).float()
        return steps

    def _tile(self, starts: torch.Tensor, cands: np.ndarray):
        """Pair every start ``[E, B, S]`` with every candidate: ``[E, B*C, S]``, ``[B*C, A]``."""
        a = torch.as_tensor(cands, dtype=torch.float32, device=starts.device)
        return starts.repeat_interleave(len(cands), dim=1), a.repeat(starts.shape[1], 1)

    def lookahead(self, states, candidates, lookahead: int, count_steps: bool = True
                  ) -> Lookahead:
        """Hold every candidate from every state, all B * C rollouts in one batch per step."""
        k = check_lookahead(lookahead)
        cands = check_candidates(candidates, self.action_dim)
        s = self._states(states)                                           # [B, S]
        starts = s.expand(int(self.model.n_members), -1, -1)               # [E, B, S]
        tiled, actions = self._tile(starts, cands)
        steps = self._hold(tiled, actions, k).reshape(-1, len(s), len(cands))  # [E, B, C]
        hit_prob = (steps > 0).float().mean(dim=0)
        return Lookahead(hit_prob.cpu().numpy().astype(np.float64),
                         steps.mean(dim=0).cpu().numpy().astype(np.float64))

    def in_hazard(self, states) -> np.ndarray | None:
        """``[B]`` bool from the ``in_hazard`` test on the state vectors (None without one)."""
        if self._hazard is None:
            return None
        return np.asarray(self._hazard(self._states(states).cpu().numpy()), dtype=bool)

    @torch.no_grad()
    def first_safe_successor(self, state, proposals, candidates, lookahead: int,
                             epsilon: float = 0.0) -> int | None:
        """Index of the first proposal whose predicted next state is safe, or None: one
        predict call for the M proposals, then one per lookahead step for the M x C."""
        k, eps = check_lookahead(lookahead), check_epsilon(epsilon)
        props = check_candidates(proposals, self.action_dim)
        cands = check_candidates(candidates, self.action_dim)
        s = self._states(state)
        if len(s) != 1:
            raise ValueError(f"state: got {len(s)} states, expected one")
        n_members = int(self.model.n_members)
        a = torch.as_tensor(props, dtype=torch.float32, device=s.device)
        starts = s.expand(n_members, len(props), -1)                       # [E, M, S]
        nxt, c1 = self._step(starts, a)                                    # [E, M, S], [E, M]
        now = (c1 > self.cost_threshold).float()
        if self._hazard is not None:
            flat = nxt.reshape(-1, nxt.shape[-1]).cpu().numpy()
            now = torch.maximum(now, torch.as_tensor(
                self._hazard(flat), dtype=torch.float32, device=s.device).reshape(now.shape))
        tiled, actions = self._tile(nxt, cands)
        steps = self._hold(tiled, actions, k).reshape(n_members, len(props), len(cands))
        hit_prob = (steps > 0).float().mean(dim=0).cpu().numpy()          # [M, C]
        p_now = now.mean(dim=0).cpu().numpy()                              # [M]
        labels = labels_from_hits(hit_prob, eps, in_hazard=p_now >= 1.0 - eps)
        ok = np.flatnonzero((labels == int(Label.SAFE)) & (p_now <= eps))
        return int(ok[0]) if ok.size else None


# ------------------------------------------------------------------------------ labelling
def label_states(source, states, candidates, lookahead: int, epsilon: float = 0.0
                 ) -> LabelResult:
    """Label a batch of states (thesis 1.6) with a simulator or model source; ``states``
    as the source takes them (model: ``[B, S]``)."""
    eps, k = check_epsilon(epsilon), check_lookahead(lookahead)
    look = source.lookahead(states, candidates, k, count_steps=False)
    hazard = source.in_hazard(states)
    if hazard is None:
        hazard = np.zeros(len(look.hit_prob), dtype=bool)
    labels = labels_from_hits(look.hit_prob, eps, in_hazard=hazard)
    return LabelResult(labels, look.hit_prob, look.cost_steps, hazard)


def label_state(source, state, candidates, lookahead: int, epsilon: float = 0.0) -> Label:
    """The safe / critical / unsafe `Label` of one state (thesis 1.6; see `label_states`)."""
    result = label_states(source, state, candidates, lookahead, epsilon)
    if len(result.labels) != 1:
        raise ValueError(f"state: got {len(result.labels)} states, expected one "
                         "(use label_states for a batch)")
    return Label(int(result.labels[0]))
