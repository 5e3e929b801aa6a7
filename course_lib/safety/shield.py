"""A safety shield for random exploration: collect data without driving into hazards (thesis 1.6).

The first data set of the loop comes from random actions (thesis 3.3), which blunder into
hazards. The shield takes the first of ``n_proposals`` uniform random actions whose next
state is **safe** by a source's lookahead, so the action stays uniform over the safe
proposals; when none is (the robot is already critical or unsafe) it falls back to the
**safest candidate** (fewest hazard steps, then lowest hit probability, ties at random).
`explore` runs episodes with or without a shield and records what the data looks like.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from course_lib.safety.continuous import check_candidates
from course_lib.safety.labels import check_epsilon, check_lookahead
from course_lib.validation import check_int, check_optional


class ShieldStats(NamedTuple):
    """How often the shield stepped in: decisions, proposals rejected, fallbacks used."""

    decisions: int
    rejected: int
    fallbacks: int


class Shield:
    """Random exploration filtered by a lookahead (thesis 1.6, 3.3; module doc) of a
    `SimulatorSource` (which reads the env's own state) or a `ModelSource`. ``candidates``
    ``[C, A]``: the held actions of the lookahead and the fallback set; ``low`` / ``high``:
    the proposals' action box; ``seed`` fixes every random choice."""

    def __init__(self, source, candidates, lookahead: int = 10, epsilon: float = 0.0,
                 n_proposals: int = 8, low=-1.0, high=1.0, seed: int | None = 0):
        self.source = source
        self.candidates = check_candidates(candidates, source.action_dim)
        self.lookahead = check_lookahead(lookahead)
        self.epsilon = check_epsilon(epsilon)
        self.n_proposals = check_int("n_proposals", n_proposals)
        self.low = np.broadcast_to(np.asarray(low, np.float64), (source.action_dim,)).copy()
        self.high = np.broadcast_to(np.asarray(high, np.float64), (source.action_dim,)).copy()
        self.rng = np.random.default_rng(seed)
        self._decisions = self._rejected = self._fallbacks = 0

    @property
    def stats(self) -> ShieldStats:
        """Counts since construction (or `reset_stats`)."""
        return ShieldStats(self._decisions, self._rejected, self._fallbacks)

    def reset_stats(self) -> None:
        self._decisions = self._rejected = self._fallbacks = 0

    def safest_candidate(self, state) -> int:
        """Index of the candidate with the fewest hazard steps, then lowest hit probability."""
        look = self.source.lookahead(self._state(state), self.candidates, self.lookahead,
                                     count_steps=True)
        steps, prob = look.cost_steps[0], look.hit_prob[0]
        best = np.flatnonzero((steps == steps.min()) & (prob == prob[steps == steps.min()].min()))
        return int(self.rng.choice(best))

    def act(self, state=None) -> np.ndarray:
        """One shielded exploration action for the current state, ``[A]`` float64."""
        proposals = self.rng.uniform(self.low, self.high, size=(self.n_proposals, len(self.low)))
        chosen = self._first_safe(proposals, state)
        self._decisions += 1
        if chosen is not None:
            self._rejected += chosen
            return proposals[chosen].copy()
        self._rejected += self.n_proposals
        self._fallbacks += 1
        return self.candidates[self.safest_candidate(state)].copy()

    def filter(self, action, state=None) -> np.ndarray:
        """Let a chosen action (e.g. the MPC plan's first) through if its next state is
        safe; otherwise the safest candidate from ``state`` (the shield around MPC)."""
        if self.keep(action, state):
            return np.array(action, dtype=np.float64).reshape(-1)
        self._decisions += 1
        self._fallbacks += 1
        return self.candidates[self.safest_candidate(state)].copy()

    def keep(self, action, state=None) -> bool:
        """Whether a held exploration action may be kept for one more decision: its next
        state is safe (`ShieldedAgent` with ``hold`` > 1). Kept, it counts as a decision;
        not kept, as a rejected proposal, and `act` then draws the decision's action."""
        action = np.asarray(action, dtype=np.float64).reshape(1, -1)
        if self._first_safe(action, state) is not None:
            self._decisions += 1
            return True
        self._rejected += 1
        return False

    def _state(self, state):
        return None if getattr(self.source, "uses_env_state", False) else state  # env's own

    def _first_safe(self, proposals, state) -> int | None:
        return self.source.first_safe_successor(self._state(state), proposals, self.candidates,
                                                self.lookahead, self.epsilon)


class ShieldedAgent:
    """An agent whose every action passes through a `Shield` (thesis 1.6): shielded random
    exploration (``agent=None``, `Shield.act`) or the agent's action checked (`Shield.filter`).
    ``hold`` (exploration only) keeps each drawn action for up to that many decisions, like
    `course_lib.mpc.RandomAgent`'s ``hold``, re-checked at every one (`Shield.keep`)."""

    def __init__(self, shield: Shield, agent=None, hold: int = 1):
        hold = check_int("hold", hold)
        if agent is not None and hold != 1:
            raise ValueError(f"hold: got {hold!r} with an agent; hold applies to shielded "
                             "random exploration (agent=None) only")
        self.shield, self.agent, self.hold = shield, agent, int(hold)
        self._held, self._left = None, 0

    @property
    def last_info(self):
        return getattr(self.agent, "last_info", None)

    def reset(self, seed: int | None = None) -> None:
        if self.agent is not None:
            self.agent.reset(seed=seed)
        if seed is not None:
            self.shield.rng = np.random.default_rng(seed)
        self._held, self._left = None, 0

    def act(self, obs) -> np.ndarray:
        if self.agent is not None:
            return self.shield.filter(self.agent.act(obs), obs)
        if self._left > 0 and self.shield.keep(self._held, obs):
            self._left -= 1
        else:
            self._held, self._left = self.shield.act(obs), self.hold - 1
        return self._held.copy()


class ExplorationLog(NamedTuple):
    """What exploration produced: per-episode costs ``[n_episodes]``; per transition ``[T, ...]``
    the arrays below (positions after the step, NaN without ``robot_pos``); the shield's counts."""

    episode_costs: np.ndarray
    observations: np.ndarray
    actions: np.ndarray
    next_observations: np.ndarray
    rewards: np.ndarray
    costs: np.ndarray
    positions: np.ndarray
    episodes: np.ndarray
    stats: ShieldStats | None
    wall_s: float


def explore(env, n_episodes: int, shield: Shield | None = None, seed: int = 0,
            max_steps: int | None = None, progress: bool = False) -> ExplorationLog:
    """Random (or shielded random) exploration of a 6-tuple env (thesis 3.3, 1.6): episode e
    is reset with seed ``seed + e``; ``max_steps`` caps each episode (default: the env's own)."""
    from tqdm.auto import tqdm

    n_episodes = check_int("n_episodes", n_episodes)
    max_steps = check_optional(check_int, "max_steps", max_steps)
    space = env.action_space
    low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
    rng = np.random.default_rng(seed)
    if shield is not None:
        shield.reset_stats()
    ep_costs, obs_log, act_log, next_log, rew_log, cost_log, pos_log, ep_log = (
        [] for _ in range(8))
    start = time.perf_counter()
    for episode in tqdm(range(int(n_episodes)), desc="exploration", disable=not progress):
        obs, _ = env.reset(seed=seed + episode)
        total, t = 0.0, 0
        while True:
            action = rng.uniform(low, high) if shield is None else shield.act(obs)
            obs_log.append(np.asarray(obs, dtype=np.float64))
            obs, reward, cost, terminated, truncated, _ = env.step(action)
            next_log.append(np.asarray(obs, dtype=np.float64))
            rew_log.append(float(reward))
            pos = getattr(env, "robot_pos", None)
            pos_log.append(np.full(2, np.nan) if pos is None else np.asarray(pos)[:2])
            act_log.append(np.asarray(action, dtype=np.float64))
            cost_log.append(float(cost))
            ep_log.append(episode)
            total, t = total + float(cost), t + 1
            if terminated or truncated or (max_steps is not None and t >= max_steps):
                break
        ep_costs.append(total)
    logs = (ep_costs, obs_log, act_log, next_log, rew_log, cost_log, pos_log, ep_log)
    return ExplorationLog(*map(np.array, logs), None if shield is None else shield.stats,
                          time.perf_counter() - start)


def coverage(positions, cell: float = 0.1) -> int:
    """State coverage: how many distinct ``cell`` x ``cell`` squares the positions visit."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if not len(p):
        return 0
    return int(len(np.unique(np.floor(p / cell).astype(np.int64), axis=0)))
