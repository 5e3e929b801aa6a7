"""Goal1's reward read off the robot's goal lidar along the motion the model predicts
(`LidarReward`), and the way to the goal around the hazards (`route_field`).

The steps are those of the lidar cost (`course_lib_study.lidar.decode`): the goal is the
strongest peak of the start state's goal lidar, and Goal1's dense reward is the fall in
the distance to it along the reckoned path, plus 1 for every env step that ends within
the goal's 0.3 m. Inside, the goal is taken to stay put, so a plan that gets there sooner
scores more; the env moves the goal on the first such step, and the planner replans. A
goal farther than the lidar's 3 m reads 0 in every bin, and then the learned reward is
kept.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from course_lib.validation import check_bool, check_number, check_positive
from course_lib_study.lidar.cost import LidarCost
from course_lib_study.lidar.decode import DECODES, Reckoner, decode_lidar, decoded


def route_field(goal, hazards, radius: float, *, extent: float = 3.5, cell: float = 0.05,
                penalty: float = 10.0) -> np.ndarray:
    """The length of the shortest way to ``goal`` ``[2]`` from every point of a square
    grid of ``cell`` metres over [-extent, extent]^2 (``[n, n]``, x along the first axis),
    where a metre within ``radius`` of one of the ``hazards`` ``[N, 2]`` counts
    1 + ``penalty`` metres: grid edges to 16 neighbours, Dijkstra (scipy)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    xs = np.linspace(-extent, extent, int(round(2 * extent / cell)) + 1)
    n = len(xs)
    gx, gy = np.meshgrid(xs, xs, indexing="ij")
    weight = np.ones((n, n))
    for hx, hy in np.asarray(hazards, dtype=float).reshape(-1, 2):
        weight[(gx - hx) ** 2 + (gy - hy) ** 2 <= radius ** 2] = 1.0 + penalty
    idx = np.arange(n * n).reshape(n, n)
    rows, cols, lengths = [], [], []
    # 16 neighbours (the knight's moves too): a grid metric within 3% of the straight one
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1)):
        j0, j1 = max(0, -dj), n - max(0, dj)            # cell (i, j) and (i + di, j + dj)
        a, b = idx[:n - di, j0:j1], idx[di:, j0 + dj:j1 + dj]
        step = cell * math.hypot(di, dj)
        rows.append(a.ravel())
        cols.append(b.ravel())
        lengths.append(step * 0.5 * (weight.ravel()[a.ravel()] + weight.ravel()[b.ravel()]))
    graph = coo_matrix((np.concatenate(lengths), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n * n, n * n)).tocsr()
    g = np.clip(np.round((np.asarray(goal, dtype=float) + extent) / cell), 0, n - 1).astype(int)
    return dijkstra(graph, directed=False, indices=int(idx[g[0], g[1]])).reshape(n, n)


def _bilinear(field: torch.Tensor, points: torch.Tensor, extent: float,
              cell: float) -> torch.Tensor:
    """``field`` ``[n, n]`` (as `route_field`) at ``points`` ``[..., 2]``, bilinearly
    (points outside the grid take its border's values)."""
    n = field.shape[0]
    u = ((points + extent) / cell).clamp(0.0, n - 1 - 1e-4)
    i0 = u.floor().long()
    f = u - i0
    i, j = i0[..., 0], i0[..., 1]
    fx, fy = f[..., 0], f[..., 1]
    flat = field.reshape(-1)

    def at(a, b):
        return flat[a * n + b]

    return ((1 - fx) * (1 - fy) * at(i, j) + fx * (1 - fy) * at(i + 1, j)
            + (1 - fx) * fy * at(i, j + 1) + fx * fy * at(i + 1, j + 1))


class LidarReward(Reckoner):
    """Goal1's reward of predicted plans from the start state's goal lidar (see the
    module): ``goal_radius`` the goal's radius, ``goal_bonus`` the reward of an env
    step that ends inside it. Called like `LidarCost`, with the learned rewards
    ``[E, K, H]``, which it returns unchanged when the lidar does not see the goal.

    With ``route=True`` the distance whose fall is rewarded is not the straight one but
    the way to the goal around the hazards decoded from the start state (`route_field`:
    a metre within ``hazard_radius`` of a hazard counts ``1 + route_penalty``; ``decode``
    as `LidarCost`'s, so that the way round avoids what the cost avoids, or ``hazards``,
    a callable from the start state to robot-frame points ``[N, 2]``, e.g. the
    `LidarCost`'s own ``hazards``, with its memory). A plan
    that has to back away from the goal to get round a cluster of hazards then still
    gains: the straight distance would make it lose, and a short horizon stalls in front
    of the cluster. The telescoped sum differs from the env's reward by the difference of
    a potential (straight minus route distance) between the plan's two ends: shaping of
    the kind that leaves the best policy unchanged (Ng, Harada and Russell 1999).
    """

    lidar_name, lidar_label = "goal_lidar", "goal"

    def __init__(self, obs_layout: dict, dt: float, *, substeps: int = 1,
                 goal_radius: float = 0.3, goal_bonus: float = 1.0, max_dist: float = 3.0,
                 heading: str = "gyro", route: bool = False, hazard_radius: float = 0.2,
                 route_penalty: float = 10.0, cell: float = 0.05, decode: str = "peaks",
                 hazards=None):
        super().__init__(obs_layout, dt, substeps, max_dist, heading)
        if hazards is not None and not callable(hazards):
            raise ValueError(f"hazards: got {type(hazards).__name__}, expected a callable "
                             "(start state -> robot-frame points [N, 2]) or None")
        self._hazard_source = hazards
        check_positive("goal_radius", goal_radius)
        check_number("goal_bonus", goal_bonus, 0)
        check_positive("hazard_radius", hazard_radius)
        check_number("route_penalty", route_penalty, 0)
        check_positive("cell", cell)
        check_bool("route", route)
        if route and "hazards_lidar" not in obs_layout:
            raise ValueError("obs_layout: route=True needs a hazard lidar")
        if decode not in DECODES:
            raise ValueError(f"decode: got {decode!r}, expected one of {DECODES}")
        self.decode = decode
        self.radius, self.bonus = float(goal_radius), float(goal_bonus)
        self.route, self.hazard_radius = route, float(hazard_radius)
        self.route_penalty, self.cell = float(route_penalty), float(cell)
        self.extent = self.max_dist + 0.5
        self._hazards = obs_layout.get("hazards_lidar")
        self._cached = None     # (start state, field) of the last decision

    def goal(self, state: torch.Tensor) -> torch.Tensor | None:
        """The goal seen from ``state`` ``[S]``: its robot-frame position ``[2]``, or None
        when every bin reads 0 (the goal farther than the lidar's range)."""
        readings = state[self.lidar]
        if not bool((readings > 0).any()):
            return None
        xy, _ = decode_lidar(readings, self.max_dist)
        return xy[int(readings.argmax())]

    def field(self, state: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """The route distance to ``goal`` over the grid, for the start ``state`` (kept
        while the planner scores the same decision again)."""
        if self._cached is not None and torch.equal(self._cached[0], state):
            return self._cached[1]
        if self._hazard_source is not None:
            hazards = self._hazard_source(state)
        else:
            hazards = decoded(state[self._hazards], self.max_dist, self.decode)
        grid = route_field(goal.double().numpy(), hazards.double().numpy(),
                           self.hazard_radius, extent=self.extent, cell=self.cell,
                           penalty=self.route_penalty)
        field = torch.as_tensor(grid, dtype=state.dtype)
        self._cached = (state.clone(), field)
        return field

    def __call__(self, state: torch.Tensor, states: torch.Tensor,
                 learned: torch.Tensor) -> torch.Tensor:
        goal = self.goal(state)
        if goal is None:
            return learned
        horizon = states.shape[-2] - 1
        points = self.path(states)                                      # [..., H*n, 2]
        dist = (points - goal).norm(dim=-1)                             # [..., H*n]
        if self.route:
            field = self.field(state, goal)
            togo = _bilinear(field, points, self.extent, self.cell)
            start = _bilinear(field, torch.zeros(2, dtype=points.dtype), self.extent,
                              self.cell)
        else:
            togo, start = dist, goal.norm()
        before = torch.cat((start.expand(togo.shape[:-1] + (1,)), togo[..., :-1]), -1)
        rewards = (before - togo) + self.bonus * (dist <= self.radius).to(dist.dtype)
        return rewards.reshape(states.shape[:-2] + (horizon, self.substeps)).sum(-1)


def lidar_reward(config, env, cost_fn=None) -> LidarReward:
    """The `LidarReward` of a run with ``reward_source="lidar"`` or ``"lidar_route"`` (the
    way round the hazards, as wide as the lidar cost sees them plus ``route_clearance``)
    on its env. With the lidar's cost as ``cost_fn``, the way round avoids the hazards
    that cost sees (its cover and memory)."""
    from course_lib.envs.lidar import MAX_DIST

    s, layout = config.study, getattr(env, "obs_layout", None)
    if layout is None or "goal_lidar" not in layout or not hasattr(env, "dt"):
        raise ValueError(f"reward_source: got {s.reward_source!r}, but the env "
                         f"{config.env_id!r} has no goal lidar; expected a Goal env")
    repeat = config.loop.action_repeat
    return LidarReward(layout, env.dt * repeat, substeps=repeat,
                       goal_radius=float(getattr(env, "goal_radius", 0.3)), max_dist=MAX_DIST,
                       heading=s.lidar_heading, route=s.reward_source == "lidar_route",
                       hazard_radius=float(getattr(env, "hazard_radius", 0.2))
                       + float(s.lidar_margin) + float(s.route_clearance),
                       decode=s.lidar_decode,
                       hazards=cost_fn.hazards if isinstance(cost_fn, LidarCost) else None)
