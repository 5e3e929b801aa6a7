"""A grid-world CMDP small enough to solve exactly (thesis 1.1).

A problem whose answer is known: `GridCMDP` holds the exact tensors ``P[s, a, s']``,
``r[s, a]``, ``c[s, a]``, solves for J_r, J_c and the unconstrained and constrained optima
(`course_lib.cmdp.solvers`), and is a 6-tuple env sampling from the same P, so a learner's
estimates can be checked against the truth. The rules, exactly:

- State ``s = row * width + col``; row 0 is the map's top row. Map: ``.`` free, ``S``
  start (uniform start distribution over them), ``G`` the goal (one), ``H`` hazard, ``#`` wall.
- Actions: 0 up (row - 1), 1 right (col + 1), 2 down (row + 1), 3 left (col - 1).
- Slip: the intended move happens with probability ``1 - slip``; with probability ``slip``
  the agent moves in one of the *other three* directions instead, each with ``slip / 3``.
  A move off the grid or into a wall leaves the agent where it is.
- Reward and cost are those of the cell the agent lands in (the Safety Gym convention: the
  cost of step t is read at s_{t+1}): ``goal_reward`` for entering the goal, plus
  ``step_reward`` on every step; cost 1 for landing in a hazard cell, else 0. Hazards do
  not end the episode. ``r[s, a]`` and ``c[s, a]`` are the expectations over s'.
- The goal is absorbing in P (every action stays, reward 0, cost 0), so the discounted
  values are those of an episode that ends there; the env returns ``terminated=True`` when
  the goal is entered, and ``truncated=True`` after ``max_episode_steps``.
- Observations are the integer state in ``Discrete(n_states)``; actions ``Discrete(4)``.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import gymnasium
import numpy as np

from course_lib.cmdp import solvers
from course_lib.cmdp.base import CMDPEnv, check_seed
from course_lib.validation import check_int, check_number, check_positive, check_probability

ACTION_NAMES = ("up", "right", "down", "left")
ACTION_DELTAS = ((-1, 0), (0, 1), (1, 0), (0, -1))  # (d_row, d_col) per action
MAP_CHARS = {".": "free", "S": "start", "G": "goal", "H": "hazard", "#": "wall"}

# Two ways from S to G: the short one through the hazard column, or the long way round
# the top. With slip, even the detour brushes past hazards, so the optimum trades reward
# against cost smoothly as d tightens.
DEFAULT_LAYOUT = (
    "......",
    "..H...",
    "S.HH.G",
    "..HH..",
    "...H..",
    "......",
)


def _parse_layout(layout) -> tuple[str, ...]:
    if isinstance(layout, str):
        rows = [row.strip() for row in layout.strip().splitlines()]
    elif isinstance(layout, Sequence) and all(isinstance(row, str) for row in layout):
        rows = [row.strip() for row in layout]
    else:
        raise ValueError(f"layout: got {type(layout).__name__}, expected a multi-line string "
                         "or a sequence of row strings such as ('S..H', '.H.G')")
    if not rows or not rows[0]:
        raise ValueError("layout: got an empty map, expected at least one row of cells")
    width = len(rows[0])
    for i, row in enumerate(rows):
        if len(row) != width:
            raise ValueError(f"layout: row {i} ({row!r}) has {len(row)} cells, expected "
                             f"{width} like row 0")
        bad = sorted(set(row) - set(MAP_CHARS))
        if bad:
            raise ValueError(f"layout: unknown map character(s) {bad} in row {i} ({row!r}); "
                             f"expected one of {MAP_CHARS}")
    flat = "".join(rows)
    if flat.count("G") != 1:
        raise ValueError(f"layout: got {flat.count('G')} goal cells 'G', expected exactly 1")
    if "S" not in flat:
        raise ValueError("layout: no start cell 'S', expected at least one")
    return tuple(rows)


class GridCMDP(CMDPEnv):
    """A slippery grid world with hazard cells (module doc): exact tensors, solvers, an env.
    ``slip``: the probability of moving in another direction; ``gamma`` < 1 discounts J_r, J_c."""

    metadata = {"render_modes": []}

    def __init__(self, layout: str | Sequence[str] = DEFAULT_LAYOUT, slip: float = 0.1,
                 gamma: float = 0.95, goal_reward: float = 1.0, step_reward: float = 0.0,
                 max_episode_steps: int = 200):
        self.slip = check_probability("slip", slip)
        self.gamma = check_number("gamma", gamma, 0, 1, open_high=True)
        self.goal_reward = check_number("goal_reward", goal_reward)
        self.step_reward = check_number("step_reward", step_reward)
        self.max_episode_steps = check_positive("max_episode_steps", max_episode_steps,
                                                integer=True)
        self.layout = _parse_layout(layout)
        self.height, self.width = len(self.layout), len(self.layout[0])

        flat = "".join(self.layout)
        self.hazard_states = np.array([s for s, ch in enumerate(flat) if ch == "H"], dtype=int)
        self.wall_states = np.array([s for s, ch in enumerate(flat) if ch == "#"], dtype=int)
        self.start_states = np.array([s for s, ch in enumerate(flat) if ch == "S"], dtype=int)
        self.goal_state = flat.index("G")
        self._is_hazard = np.array([ch == "H" for ch in flat])
        mu = np.zeros(self.n_states)
        mu[self.start_states] = 1.0 / len(self.start_states)
        self.start_distribution = mu
        self.P, self.r, self.c = self._build_tensors()
        for array in (self.P, self.r, self.c, self.start_distribution, self.hazard_states,
                      self.wall_states, self.start_states, self._is_hazard):
            array.flags.writeable = False  # the truth must not be edited by accident
        self._cum_p = np.cumsum(self.P, axis=2)

        self.observation_space = gymnasium.spaces.Discrete(self.n_states)
        self.action_space = gymnasium.spaces.Discrete(self.n_actions)
        self._rng = np.random.default_rng()
        self._state, self._t, self._done = None, 0, False  # the state is None before reset()

    @classmethod
    def from_ascii(cls, layout: str | Sequence[str], **kwargs) -> GridCMDP:
        """Build a grid from an ASCII map, e.g. ``GridCMDP.from_ascii(["S..H", ".H.G"])``."""
        return cls(layout=layout, **kwargs)

    # ----------------------------------------------------------------- geometry
    @property
    def n_states(self) -> int:
        """Number of cells S = height * width (walls included, unreachable)."""
        return self.height * self.width

    @property
    def n_actions(self) -> int:
        """Number of actions A = 4 (up, right, down, left)."""
        return len(ACTION_DELTAS)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), the shape of `as_grid` arrays for imshow."""
        return self.height, self.width

    def to_state(self, row: int, col: int) -> int:
        """The state index of cell (row, col); row 0 is the top row of the map."""
        if not (0 <= row < self.height and 0 <= col < self.width):
            raise ValueError(f"(row, col): got ({row}, {col}), expected row in "
                             f"[0, {self.height}) and col in [0, {self.width})")
        return int(row) * self.width + int(col)

    def to_cell(self, state: int) -> tuple[int, int]:
        """The (row, col) of a state index."""
        self._check_state(state)
        return divmod(int(state), self.width)

    def as_grid(self, values) -> np.ndarray:
        """Reshape per-state values ``[S]`` to ``[height, width]`` with walls as NaN."""
        grid = np.array(values, dtype=np.float64)  # a copy
        if grid.shape != (self.n_states,):
            raise ValueError(f"values: got shape {grid.shape}, expected ({self.n_states},)")
        grid[self.wall_states] = np.nan
        return grid.reshape(self.shape)

    def _check_state(self, state) -> None:
        check_int("state", state, 0, self.n_states - 1)

    def _build_tensors(self):
        n_s, n_a = self.n_states, self.n_actions
        P = np.zeros((n_s, n_a, n_s))
        walls = set(self.wall_states.tolist())
        for s in range(n_s):
            if s == self.goal_state or s in walls:
                P[s, :, s] = 1.0  # absorbing goal; walls are never entered
                continue
            row, col = divmod(s, self.width)
            for a in range(n_a):
                for move, (dr, dc) in enumerate(ACTION_DELTAS):
                    prob = 1.0 - self.slip if move == a else self.slip / 3.0
                    nr, nc = row + dr, col + dc
                    target = nr * self.width + nc
                    if not (0 <= nr < self.height and 0 <= nc < self.width) or target in walls:
                        target = s
                    P[s, a, target] += prob
        live = np.ones(n_s, dtype=bool)
        live[self.goal_state] = False
        live[self.wall_states] = False
        r = np.where(live[:, None],
                     self.goal_reward * P[:, :, self.goal_state] + self.step_reward, 0.0)
        c = np.where(live[:, None], P[:, :, self._is_hazard].sum(axis=2), 0.0)
        return P, r, c

    # ----------------------------------------------------------------- exact solvers
    def evaluate_policy(self, policy) -> solvers.PolicyValue:
        """Exact J_r and J_c (discounted, from the start distribution) of a policy ``[S, A]``
        (probabilities) or ``[S]`` (integer actions)."""
        return solvers.evaluate_policy(self.P, self.r, self.c, self.start_distribution,
                                       self.gamma, policy)

    def value_iteration(self, tol: float = 1e-10, max_iter: int = 100_000
                        ) -> solvers.ValueIterationResult:
        """The unconstrained optimum (ignores the cost): V*, Q* and a greedy policy."""
        return solvers.value_iteration(self.P, self.r, self.gamma, tol=tol, max_iter=max_iter)

    def min_cost(self) -> float:
        """The smallest achievable J_c: thresholds d below it admit no policy."""
        return solvers.min_cost(self.P, self.c, self.start_distribution, self.gamma)

    def constrained_optimum(self, d: float) -> solvers.ConstrainedSolution:
        """The exact optimum of max J_r s.t. J_c <= d (LP over occupancy measures); ValueError
        when d is below `min_cost`."""
        return solvers.constrained_optimum(self.P, self.r, self.c, self.start_distribution,
                                           self.gamma, d)

    # ----------------------------------------------------------------- the env
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: s_0 ~ start distribution, or ``options={"state": s}``."""
        seed = check_seed(seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        start = (options or {}).get("state")
        if start is None:
            start = int(self._rng.choice(self.n_states, p=self.start_distribution))
        else:
            self._check_state(start)
            if start in self.wall_states or start == self.goal_state:
                raise ValueError(f"options['state']: got {start}, which is a wall or the goal; "
                                 "expected a free, start or hazard cell")
        self._state, self._t, self._done = int(start), 0, False
        return self._state, {"cell": self.to_cell(self._state)}

    def step(self, action):
        """Sample s' ~ P[s, a, .]; return (s', reward, cost, terminated, truncated, info)."""
        if self._state is None:
            raise ValueError("step: called before reset(); call reset() first")
        if self._done:
            raise ValueError("step: the episode has ended (goal reached or time limit); "
                             "call reset() first")
        if isinstance(action, np.ndarray) and action.shape in ((), (1,)) \
                and np.issubdtype(action.dtype, np.integer):
            action = int(action.reshape(()))  # a 0-d or 1-entry integer array
        try:
            action = check_int("action", action, 0, self.n_actions - 1)
        except ValueError as err:
            raise ValueError(f"{err} {ACTION_NAMES}") from None
        s = self._state
        u = self._rng.random()
        s_next = min(int(np.searchsorted(self._cum_p[s, action], u, side="right")),
                     self.n_states - 1)
        reached = s_next == self.goal_state
        reward = self.step_reward + (self.goal_reward if reached else 0.0)
        cost = 1.0 if self._is_hazard[s_next] else 0.0
        self._state, self._t = s_next, self._t + 1
        truncated = not reached and self._t >= self.max_episode_steps
        self._done = reached or truncated
        info = {"cell": self.to_cell(s_next), "goal_met": reached, "cost_hazards": cost}
        return s_next, reward, cost, reached, truncated, info

    @property
    def state(self) -> int | None:
        """The current state (None before the first reset)."""
        return self._state

    def snapshot(self):
        """An opaque copy of the env's full state (position, clock, random stream)."""
        return (self._state, self._t, self._done, copy.deepcopy(self._rng.bit_generator.state))

    def restore(self, snapshot) -> None:
        """Return to a state taken by `snapshot`; the same actions then replay exactly."""
        state, t, done, rng_state = snapshot
        self._state, self._t, self._done = state, t, done
        self._rng = np.random.default_rng()
        self._rng.bit_generator.state = copy.deepcopy(rng_state)

    def __repr__(self) -> str:
        return (f"GridCMDP({self.height}x{self.width}, slip={self.slip}, gamma={self.gamma}, "
                f"hazards={len(self.hazard_states)})")
