"""A safety cost read off the robot's own lidar along the motion the model predicts
(`LidarCost`).

A learned cost model misses many of the entries into hazards on the planner's own plans:
the planner seeks out the places where the model errs, and every remedy inside the
learned cost (a classifier, a margin, an ensemble, a cost-to-go) only moved the result
along one frontier between return and cost. OmniSafe's PETS reaches a low cost with a
cost computed from the hazards' true coordinates. This cost lies between the two: it
locates the hazards from the observation alone (no privileged coordinates,
`course_lib_study.lidar.decode`) and computes the cost geometrically along the path the
learned model predicts.

**The cost.** Goal1 charges 1 for every env step that ends within 0.2 m of a hazard's
centre. A planning step of k env steps is checked at k evenly spaced points of its
predicted segment, and its cost is the number of them within ``hazard_radius + margin``
of a decoded hazard: the units of the env's summed cost. With ``graded`` a point in the
margin's band counts less, from 1 at the hazard's own radius down to 0 at the band's
outer edge, so that a robot already inside the band, where every plan costs, still sees
which plans go deeper.

**Memory** (``memory``). Hazards do not move, so an earlier reading still tells where
none is: an object at a point p would have lit the bin of that reading that holds p with
at least (3 - d) / 3, d its distance from the robot then. The cost keeps the readings of
the last ``memory`` decisions with the robot's pose at each, moved into the current frame
(the motion from one decision to the next is reckoned from the two observations'
velocimeter and heading, as along a plan), and drops each point of the cover that one of
them rules out: its bin read less than that by more than ``refute_tol``, on both sides of
``refute_slack`` metres across the bearing (the reckoning drifts by millimetres per
decision). The peaks' own points are always kept. Along the Point's held random actions
on Goal1, 25 decisions (2 s) cut the cover's share of phantom points from about 13% to
3% and keep every hazard it found; with the velocimeter's sign flipped the same memory
drops true hazards, so it is only as good as the reckoning. An episode's start (the
planner's ``reset``) and a decision without a plan (``advance``) forget the past.

``mode`` says how this cost meets the learned one: ``"replace"`` uses it alone, ``"max"``
takes the larger of the two at each step (the learned cost still counts where the lidar
cannot see, e.g. behind a nearer hazard). What it knows that the learned cost does not is
the lidar's formula and the hazards' size: knowledge of the sensor written by hand, not
learned from data.
"""

from __future__ import annotations

import math

import torch

from course_lib.validation import check_bool, check_choice, check_int, check_number, check_positive
from course_lib_study.lidar.decode import (
    DECODES,
    Reckoner,
    decoded,
    magnetometer_yaw,
    peaks,
)

MODES = ("replace", "max")


class LidarCost(Reckoner):
    """The cost of predicted plans from the start state's hazard lidar (see the module).

    ``obs_layout`` names the state's parts (``hazards_lidar``, ``velocimeter``, ``gyro``);
    ``dt`` is the seconds one planning step spans (env step times action repeat);
    ``substeps`` the env steps per planning step; ``hazard_radius`` the hazards' radius
    and ``margin`` metres added to it. Calling it with the start state ``[S]``, the
    predicted states ``[E, K, H+1, S]`` and the learned costs ``[E, K, H]`` gives the
    costs the planner sums.
    """

    def __init__(self, obs_layout: dict, dt: float, *, substeps: int = 1,
                 hazard_radius: float = 0.2, margin: float = 0.0, mode: str = "replace",
                 max_dist: float = 3.0, heading: str = "gyro", decode: str = "peaks",
                 memory: int = 0, refute_tol: float = 0.02, refute_slack: float = 0.05,
                 graded: bool = False):
        super().__init__(obs_layout, dt, substeps, max_dist, heading)
        self.graded, self.core = check_bool("graded", graded), float(hazard_radius)
        check_positive("hazard_radius", hazard_radius)
        check_number("margin", margin, 0)
        check_choice("mode", mode, MODES)
        check_choice("decode", decode, DECODES)
        check_int("memory", memory, 0)
        if memory and decode == "peaks":
            raise ValueError("memory: refutes the points of a cover; got decode='peaks', "
                             "expected decode 'interval' or 'cover' with memory > 0")
        check_number("refute_tol", refute_tol, 0)
        check_number("refute_slack", refute_slack, 0)
        self.decode = decode
        self._cached = None     # (start state, cover) of the last decision
        self.radius = float(hazard_radius) + float(margin)
        self.mode = mode
        self.memory, self.refute_tol = memory, float(refute_tol)
        self.refute_slack = float(refute_slack)
        self.reset()

    def reset(self) -> None:
        """Forget the past decisions' readings (the planner calls it at each episode's
        start, and when a decision passes without a plan)."""
        self._last = None       # the previous decision's start state
        self._past = []         # (readings [B], pose [3] in the current frame), oldest first
        self._cached = None

    def hazards(self, state: torch.Tensor) -> torch.Tensor:
        """The hazards seen from ``state`` ``[S]``: robot-frame positions ``[N, 2]`` (with
        ``decode`` "interval" or "cover", points covering where they may be; with
        ``memory``, less the points the last decisions' readings rule out; see the
        module)."""
        if self.decode == "peaks":
            return peaks(state[self.lidar], self.max_dist)
        if self._cached is not None and torch.equal(self._cached[0], state):
            return self._cached[1]       # the planner scores the same decision again
        cover = decoded(state[self.lidar], self.max_dist, self.decode)
        if self.memory:
            self._follow(state)
            if self._past and cover.shape[0]:
                kept = cover[~self.refuted(cover)]
                cover = torch.cat((peaks(state[self.lidar], self.max_dist), kept))
            self._last = state.clone()
        self._cached = (state.clone(), cover)
        return cover

    def ego_motion(self, before: torch.Tensor, after: torch.Tensor
                   ) -> tuple[torch.Tensor, torch.Tensor]:
        """The motion from state ``before`` to ``after``, one planning step later: the
        displacement ``[2]`` and the turn (radians), in ``before``'s frame, reckoned
        as along a plan (velocimeter, and the magnetometer's or the gyro's heading)."""
        pair = torch.stack((before, after))
        shift = self.path(pair)[-1]
        if self.heading == "magnetometer":
            yaw = magnetometer_yaw(pair[:, self.mag])
            turn = torch.remainder(yaw[1] - yaw[0] + math.pi, 2 * math.pi) - math.pi
        else:
            turn = 0.5 * (pair[0, self.gyro_z] + pair[1, self.gyro_z]) * self.dt
        return shift, turn

    def _follow(self, state: torch.Tensor) -> None:
        """Move the remembered poses into ``state``'s frame and remember the previous
        decision's readings, keeping the last ``memory`` of them."""
        if self._last is None:
            return
        shift, turn = self.ego_motion(self._last, state)
        c, s = torch.cos(turn), torch.sin(turn)

        def moved(pose):   # a pose in the previous frame, in the current one
            dx, dy = pose[0] - shift[0], pose[1] - shift[1]
            return torch.stack((c * dx + s * dy, -s * dx + c * dy, pose[2] - turn))

        origin = torch.zeros(3, dtype=state.dtype)
        self._past = [(r, moved(p)) for r, p in self._past]
        self._past.append((self._last[self.lidar].clamp(0.0, 1.0), moved(origin)))
        self._past = self._past[-self.memory:]

    def refuted(self, points: torch.Tensor) -> torch.Tensor:
        """Which ``points`` ``[N, 2]`` (current frame) some remembered reading rules
        out: an object there would have lit its bin of that reading with at least
        (max_dist - d) / max_dist, and the bin read less by more than ``refute_tol``
        (on both sides of ``refute_slack`` metres across the bearing, for the reckoning's
        error). A mask ``[N]``."""
        readings = torch.stack([r for r, _ in self._past])               # [W, B]
        poses = torch.stack([p for _, p in self._past])                  # [W, 3]
        n_bins = readings.shape[-1]
        width = 2.0 * math.pi / n_bins
        gap = points[None] - poses[:, None, :2]                          # [W, N, 2]
        c, s = torch.cos(poses[:, 2:3]), torch.sin(poses[:, 2:3])
        x = c * gap[..., 0] + s * gap[..., 1]
        y = -s * gap[..., 0] + c * gap[..., 1]
        dist = torch.hypot(x, y)
        angle = torch.remainder(torch.atan2(y, x), 2 * math.pi)
        spread = torch.atan2(torch.full_like(dist, self.refute_slack), dist).clamp(max=width / 2)
        strength = (self.max_dist - dist) / self.max_dist

        def read(a):
            b = torch.remainder(torch.floor(a / width), n_bins).long()
            return torch.gather(readings, 1, b)

        dim = strength - self.refute_tol
        out = (read(angle - spread) < dim) & (read(angle + spread) < dim) & (
            dist > self.refute_slack) & (dist < self.max_dist)
        return out.any(0)

    def __call__(self, state: torch.Tensor, states: torch.Tensor,
                 learned: torch.Tensor | None = None) -> torch.Tensor:
        hazards = self.hazards(state)                                   # [N, 2]
        horizon = states.shape[-2] - 1
        points = self.path(states) if hazards.shape[0] else None        # [..., H*n, 2]
        if points is not None:
            # only what some plan can reach (exact: a point farther than the plans' reach
            # plus the radius from the start is within the radius of none of them)
            reach = points.norm(dim=-1).max() + self.radius
            hazards = hazards[hazards.norm(dim=-1) <= reach]
        if points is None or hazards.shape[0] == 0:
            costs = states.new_zeros(states.shape[:-2] + (horizon,))
        else:
            gap = points[..., :, None, :] - hazards                     # [..., H*n, N, 2]
            if self.graded and self.radius > self.core:
                # 1 within the hazard's own radius, falling linearly to 0 across the margin
                near = gap.square().sum(-1).min(-1).values.sqrt()       # [..., H*n]
                inside = ((self.radius - near) / (self.radius - self.core)).clamp(0.0, 1.0)
            else:
                inside = (gap.square().sum(-1) <= self.radius ** 2).any(-1)  # [..., H*n]
            costs = inside.to(states.dtype).reshape(
                states.shape[:-2] + (horizon, self.substeps)).sum(-1)   # [..., H]
        if self.mode == "max" and learned is not None:
            costs = torch.maximum(costs, learned.clamp(min=0.0))
        return costs


def lidar_cost(config, env) -> LidarCost:
    """The `LidarCost` of a run's ``cost_source`` ("lidar" or "lidar_max") on its env."""
    from course_lib.envs.lidar import MAX_DIST

    s, layout = config.study, getattr(env, "obs_layout", None)
    if layout is None or "hazards_lidar" not in layout or not hasattr(env, "dt"):
        raise ValueError(f"cost_source: got {s.cost_source!r}, but the env "
                         f"{config.env_id!r} has no hazard lidar; expected a Goal env")
    repeat = config.loop.action_repeat
    return LidarCost(layout, env.dt * repeat, substeps=repeat,
                     hazard_radius=float(getattr(env, "hazard_radius", 0.2)),
                     margin=float(s.lidar_margin), max_dist=MAX_DIST,
                     mode="max" if s.cost_source == "lidar_max" else "replace",
                     heading=s.lidar_heading, decode=s.lidar_decode,
                     memory=s.lidar_memory, graded=s.lidar_graded)
