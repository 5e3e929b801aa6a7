"""A safety cost read off the robot's own lidar, along the motion the model predicts.

Issue 10 found that a learned cost model misses the entries into hazards on the
planner's own plans (the planner exploits its errors), and that every remedy inside a
learned cost (classifier, margin, ensemble, cost-to-go) moved the result along one
frontier between return and cost. OmniSafe's PETS reaches its low cost with a cost
computed from the hazards' true coordinates. This module sits between the two: the
hazards are located from the *observation only* (no privileged coordinates), and the
cost is computed geometrically along the ego motion that the learned model predicts.

1. **Decoding the lidar** (specs/goal1-environment.md). An object at planar distance d
   and robot-frame angle phi lights its bin b = floor(phi / w) with strength
   s = (3 - d) / 3, and leaks a s into bin b + 1 and (1 - a) s into bin b - 1, with
   a = phi / w - b its place inside the bin. A bin whose reading is at least both of its
   neighbours' is taken to hold an object; its distance is 3 (1 - s) and, since each
   neighbour reads *at least* the leak (another object may read higher there), a lies in
   ``[1 - s_{b-1} / s, s_{b+1} / s]``: the midpoint of that interval, clipped to [0, 1],
   is used. An isolated object is recovered exactly; one hidden by a nearer object in its
   bin or the next is not seen at all (it is farther away than the one that hides it).
1b. **Covering what the lidar may show** (`cover_lidar`). Goal1's eight hazards lie as
   close as 0.36 m to each other, so from a metre away two of them often fall in
   neighbouring bins; the farther one then reads less than the nearer and makes no peak
   of its own. On Goal1's layouts the peaks find 80% of the hazards within 1 m (to
   within 0.1 m; `scripts/study_decode.py`), and a planner meeting one of the missing
   ones late has no plan left that avoids it. Two facts of the formula give a cover
   instead of a guess. (i) The peak object's place a is certain to lie in the interval
   above, since its leaks cannot exceed what the neighbours read: the cover keeps the
   whole arc (``"interval"``; a point for an isolated object). (ii) An isolated object
   leaks exactly its own reading, s_{b-1} + s_{b+1} = s_b; an interval wider than a
   point therefore says that a neighbour holds more than this leak, i.e. another
   object at that neighbour's own distance 3 (1 - s_j); so does a lit bin with no peak
   next to it. Within bin j such an object lies where its own leaks fit what bin j's
   neighbours read (the same interval, now with s_j; the side of a brighter neighbour
   bounds nothing), and where nowhere fits, bin j shows only a leak. The cover adds that
   arc of each such bin (``"cover"``): it finds 97% of the hazards within 1 m (the
   interval alone 86%), at the price of arcs where there is nothing (20% of its points
   within 1.5 m lie farther than 0.3 m from every hazard: one of the two neighbours
   held only the leak; 30% with an arc over the whole bin).
1c. **Remembering what was seen** (``memory``). Hazards do not move, so a reading from
   an earlier decision still tells where none is: an object at a point p would have lit
   the bin of that reading holding p with at least (3 - d) / 3, d its distance from the
   robot then. The cost keeps the last ``memory`` decisions' readings with the robot's
   pose at each, in the current frame (the motion from one decision to the next is
   reckoned from the two observations' velocimeter and heading, as along a plan), and
   drops the points of the cover that one of them rules out: its bin read less than
   that by more than ``refute_tol``, on both sides of ``refute_slack`` metres across the
   bearing (the reckoning drifts by millimetres per decision). The peaks' own points are
   always kept. Along the Point's held random actions on Goal1, 25 decisions (2 s) drop
   the cover's phantom share from 13% to 3% and keep every hazard it found (tests); with
   the velocimeter's sign flipped, the same memory drops true hazards. The start of an
   episode (the planner's ``reset``) and a decision without a plan (``advance``) forget.
2. **Dead reckoning the plan.** The model predicts the whole next observation, so the
   velocimeter (body-frame velocity) and the gyro (yaw rate) of every predicted state are
   known. Integrating them with the trapezoid rule over each planning step of ``dt``
   seconds gives the robot's pose along the plan, in the frame of the start state, which
   is the frame the hazards were decoded in. With ``heading="magnetometer"`` the heading
   is not integrated but read off each state's magnetometer (Goal1's field points along
   the world's -y, so a robot turned by yaw reads it as (-0.5 sin yaw, -0.5 cos yaw)):
   exact on true states, where the integrated yaw rate is off by 0.02 rad per planning
   step on the Point (median; 0.09 at the 90th percentile), because the Point's turn rate
   changes within a step. Over 10 planning steps of true states the reckoned position is
   then 3 mm off on the Point instead of 22 mm, 13 mm on the Car instead of 16.
3. **The cost.** Goal1's cost is 1 for every env step the robot ends within 0.2 m of a
   hazard centre. A planning step of k env steps is checked at k evenly spaced points of
   its predicted segment; the predicted cost is the number of them that lie within
   ``hazard_radius + margin`` of a decoded hazard: the same units as the env's summed cost.
   With ``graded`` a point in the margin's band counts less, from 1 at the hazard's own
   radius to 0 at the band's outer edge: a robot already in the band, where every plan
   costs, still sees which plans go deeper.
4. **The reward** (`LidarReward`), by the same steps: the goal is the strongest peak of the
   start state's goal lidar, and Goal1's dense reward is the fall in the distance to it
   along the reckoned path, plus 1 for every env step that ends within the goal's 0.3 m
   (as if the goal stayed put: a plan that gets there sooner scores more; the env moves
   the goal on the first such step, and the planner replans). A goal beyond the lidar's
   3 m reads 0 in every bin: then the learned reward is kept.

``mode`` says how this cost meets the learned one: ``"replace"`` uses it alone, ``"max"``
takes the larger of the two per step (a learned cost still counts where the lidar cannot
see, e.g. a hidden hazard). What it knows and the learned cost does not is the lidar's
formula and the hazards' size: hand-written knowledge of the sensor, stated as such on
the study page, not learned from data.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from course_lib.validation import check_positive

MODES = ("replace", "max")
DECODES = ("peaks", "interval", "cover")
HEADINGS = ("gyro", "magnetometer")


def decode_lidar(readings: torch.Tensor, max_dist: float = 3.0,
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """Object positions ``[..., B, 2]`` (robot frame) and a mask ``[..., B]`` of the bins
    judged to hold one, from pseudo-lidar readings ``[..., B]`` (module docstring, 1)."""
    if readings.shape[-1] < 3:
        raise ValueError(f"readings: got {readings.shape[-1]} bins, expected at least 3")
    n_bins = readings.shape[-1]
    s = readings.clamp(0.0, 1.0)
    prev, nxt = s.roll(1, dims=-1), s.roll(-1, dims=-1)
    found = (s > 0) & (s >= prev) & (s >= nxt)
    safe = torch.where(found, s, torch.ones_like(s))
    low = 1.0 - prev / safe           # the leak into bin b-1 is (1 - a) s <= s_{b-1}
    high = nxt / safe                 # the leak into bin b+1 is a s <= s_{b+1}
    a = (0.5 * (low.clamp(0.0, 1.0) + high.clamp(0.0, 1.0))).clamp(0.0, 1.0)
    width = 2.0 * math.pi / n_bins
    bins = torch.arange(n_bins, dtype=s.dtype, device=s.device)
    angle = (bins + a) * width
    dist = max_dist * (1.0 - s)
    xy = torch.stack((dist * torch.cos(angle), dist * torch.sin(angle)), dim=-1)
    return xy, found


def cover_lidar(readings: torch.Tensor, max_dist: float = 3.0, *, hidden: bool = True,
                spacing: float = 0.05, tol: float = 1e-3) -> torch.Tensor:
    """Points ``[N, 2]`` (robot frame) that cover every place an object the readings
    ``[B]`` show may lie (module docstring, 1b): each peak's arc over the whole interval
    its place in the bin can take, and (``hidden``), where the readings hold more than
    the peaks can leak, an arc over each bin that may hide another object. Arcs are
    sampled every ``spacing`` metres or closer; ``tol`` is how much wider than a point
    an interval must be to count as holding more than one object."""
    if readings.ndim != 1 or readings.shape[0] < 3:
        raise ValueError(f"readings: got shape {tuple(readings.shape)}, expected [B] with "
                         "at least 3 bins")
    check_positive("spacing", spacing)
    _check_nonnegative("tol", tol)
    n_bins = readings.shape[0]
    s = readings.clamp(0.0, 1.0)
    prev, nxt = s.roll(1), s.roll(-1)
    found = (s > 0) & (s >= prev) & (s >= nxt)
    safe = torch.where(s > 0, s, torch.ones_like(s))
    # where in its bin an object read as s_b may lie: its leaks are at most what the
    # neighbours read (vacuous on the side of a neighbour that reads more than s_b)
    low = (1.0 - prev / safe).clamp(0.0, 1.0)
    high = (nxt / safe).clamp(0.0, 1.0)
    lo, hi = torch.minimum(low, high), torch.maximum(low, high)
    dist = max_dist * (1.0 - s)
    arcs = [(b + float(lo[b]), b + float(hi[b]), float(dist[b]))
            for b in torch.nonzero(found).flatten().tolist()]
    # A peak whose interval is wider than a point leaks less than its neighbours read:
    # one of them holds another object. So does a lit bin next to no peak at all.
    if hidden:
        crowded = found & (hi - lo > tol)
        near_peak = found | found.roll(1) | found.roll(-1)
        suspect = (s > 0) & ~found & (crowded.roll(1) | crowded.roll(-1) | ~near_peak)
        # a hidden object that bin j shows lies where its leaks fit the neighbours'
        # readings; where no place fits, bin j shows another object's leak
        fits = suspect & (high + 1e-6 >= low)
        arcs += [(j + float(low[j]), j + float(high[j]), float(dist[j]))
                 for j in torch.nonzero(fits).flatten().tolist()]
    width = 2.0 * math.pi / n_bins
    points = []
    for start, end, d in arcs:
        count = 1 + math.ceil(d * (end - start) * width / spacing)
        angle = torch.linspace(start, end, count, dtype=s.dtype) * width
        points.append(torch.stack((d * torch.cos(angle), d * torch.sin(angle)), -1))
    if not points:
        return s.new_zeros((0, 2))
    return torch.cat(points)


def magnetometer_yaw(magnetometer: torch.Tensor) -> torch.Tensor:
    """The robot's yaw ``[...]`` from magnetometer readings ``[..., 3]``: Goal1's field is
    (0, -0.5, 0) in the world, which a robot turned by yaw reads as
    (-0.5 sin yaw, -0.5 cos yaw) in its own frame."""
    return torch.atan2(-magnetometer[..., 0], -magnetometer[..., 1])


def reckon_with_heading(velocity: torch.Tensor, yaw: torch.Tensor, dt: float,
                        substeps: int = 1) -> torch.Tensor:
    """As `dead_reckon`, with the heading ``yaw`` ``[..., H+1]`` of every state known
    (e.g. from the magnetometer) instead of integrated from the yaw rate: within a step
    heading (the shorter way round) and velocity change linearly, and each of the step's
    ``substeps`` pieces moves by its midpoint's velocity, turned by its midpoint's
    heading. Positions ``[..., H * substeps, 2]`` in the frame of the first state."""
    if velocity.shape[:-1] != yaw.shape or velocity.shape[-1] != 2:
        raise ValueError(f"velocity, yaw: got shapes {tuple(velocity.shape)} and "
                         f"{tuple(yaw.shape)}, expected [..., H+1, 2] and [..., H+1]")
    turn = torch.remainder(yaw[..., 1:] - yaw[..., :-1] + math.pi, 2 * math.pi) - math.pi
    rel = torch.cat((torch.zeros_like(yaw[..., :1]), turn.cumsum(-1)), -1)   # [..., H+1]
    mid = (torch.arange(substeps, dtype=velocity.dtype, device=velocity.device)
           + 0.5) / substeps                                                  # [n]
    head = rel[..., :-1, None] + turn[..., None] * mid                        # [..., H, n]
    v0, v1 = velocity[..., :-1, :], velocity[..., 1:, :]
    v = v0[..., None, :] + (v1 - v0)[..., None, :] * mid[:, None]            # [..., H, n, 2]
    c, s = torch.cos(head), torch.sin(head)
    step = torch.stack((c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]), -1)
    step = step * (dt / substeps)
    return step.flatten(-3, -2).cumsum(-2)


def dead_reckon(velocity: torch.Tensor, yaw_rate: torch.Tensor, dt: float,
                substeps: int = 1) -> torch.Tensor:
    """Planar positions ``[..., H * substeps, 2]`` along a predicted path, in the frame of
    its first state: ``velocity`` ``[..., H+1, 2]`` (body frame) and ``yaw_rate``
    ``[..., H+1]`` at the H+1 states, each step ``dt`` seconds, trapezoid rule; each
    step's segment is sampled at ``substeps`` evenly spaced points, its end included."""
    if velocity.shape[:-1] != yaw_rate.shape or velocity.shape[-1] != 2:
        raise ValueError(f"velocity, yaw_rate: got shapes {tuple(velocity.shape)} and "
                         f"{tuple(yaw_rate.shape)}, expected [..., H+1, 2] and [..., H+1]")
    horizon = velocity.shape[-2] - 1
    frac = torch.arange(1, substeps + 1, dtype=velocity.dtype,
                        device=velocity.device) / substeps                     # [n]
    yaw = torch.zeros_like(yaw_rate[..., 0])
    pos = torch.zeros_like(velocity[..., 0, :])
    points = []
    for j in range(horizon):
        w0, w1 = yaw_rate[..., j], yaw_rate[..., j + 1]
        v0, v1 = velocity[..., j, :], velocity[..., j + 1, :]
        # Within the step, rate and velocity change linearly from one state to the next.
        t = frac * dt                                                           # [n]
        w_t = w0[..., None] + (w1 - w0)[..., None] * frac                       # [..., n]
        yaw_t = yaw[..., None] + 0.5 * (w0[..., None] + w_t) * t                # [..., n]
        v_t = v0[..., None, :] + (v1 - v0)[..., None, :] * frac[:, None]        # [..., n, 2]
        # Body velocity averaged over [0, t], turned by the mean heading over [0, t].
        v_mean = 0.5 * (v0[..., None, :] + v_t)
        heading = 0.5 * (yaw[..., None] + yaw_t)
        c, s = torch.cos(heading), torch.sin(heading)
        dx = c * v_mean[..., 0] - s * v_mean[..., 1]
        dy = s * v_mean[..., 0] + c * v_mean[..., 1]
        seg = pos[..., None, :] + torch.stack((dx, dy), dim=-1) * t[:, None]   # [..., n, 2]
        points.append(seg)
        pos, yaw = seg[..., -1, :], yaw_t[..., -1]
    return torch.cat(points, dim=-2)


def _check_nonnegative(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
        raise ValueError(f"{name}: got {value!r}, expected a number >= 0")


def _seen(readings: torch.Tensor, max_dist: float) -> torch.Tensor:
    """The objects a lidar's ``readings`` show: robot-frame positions ``[N, 2]``."""
    xy, found = decode_lidar(readings, max_dist)
    return xy[found]


def _decoded(readings: torch.Tensor, max_dist: float, decode: str) -> torch.Tensor:
    """The hazards for ``decode`` (`DECODES`): one point per peak, or the cover's points."""
    if decode == "peaks":
        return _seen(readings, max_dist)
    return cover_lidar(readings, max_dist, hidden=decode == "cover")


class _Reckoner:
    """What `LidarCost` and `LidarReward` share: the layout's parts and the dead
    reckoning of predicted states."""

    lidar_name, lidar_label = "hazards_lidar", "hazard"

    def __init__(self, obs_layout: dict, dt: float, substeps: int, max_dist: float,
                 heading: str = "gyro"):
        if heading not in HEADINGS:
            raise ValueError(f"heading: got {heading!r}, expected one of {HEADINGS}")
        need = "magnetometer" if heading == "magnetometer" else "gyro"
        missing = [k for k in (self.lidar_name, "velocimeter", need)
                   if k not in (obs_layout or {})]
        if missing:
            raise ValueError(f"obs_layout: missing {missing}; expected a Goal env's layout "
                             f"with a {self.lidar_label} lidar, a velocimeter and a {need}")
        check_positive("dt", dt)
        check_positive("max_dist", max_dist)
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps: got {substeps!r}, expected an integer >= 1")
        self.lidar = obs_layout[self.lidar_name]
        vel = obs_layout["velocimeter"]
        self.vel = slice(vel.start, vel.start + 2)      # body-frame x and y
        self.heading = heading
        if heading == "gyro":
            self.gyro_z = obs_layout["gyro"].start + 2  # yaw rate
        else:
            mag = obs_layout["magnetometer"]
            self.mag = slice(mag.start, mag.start + 2)
        self.dt, self.substeps, self.max_dist = float(dt), substeps, float(max_dist)

    def path(self, states: torch.Tensor) -> torch.Tensor:
        """Positions ``[..., H * substeps, 2]`` along predicted states ``[..., H+1, S]``,
        with the heading integrated from the gyro's yaw rate or (``heading=
        "magnetometer"``) read off each state's magnetometer."""
        if self.heading == "magnetometer":
            yaw = magnetometer_yaw(states[..., self.mag])
            return reckon_with_heading(states[..., self.vel], yaw, self.dt, self.substeps)
        return dead_reckon(states[..., self.vel], states[..., self.gyro_z], self.dt,
                           self.substeps)


class LidarCost(_Reckoner):
    """The cost of predicted plans from the start state's hazard lidar (module docstring).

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
        if not isinstance(graded, bool):
            raise ValueError(f"graded: got {graded!r}, expected True or False")
        self.graded, self.core = graded, float(hazard_radius)
        check_positive("hazard_radius", hazard_radius)
        _check_nonnegative("margin", margin)
        if mode not in MODES:
            raise ValueError(f"mode: got {mode!r}, expected one of {MODES}")
        if decode not in DECODES:
            raise ValueError(f"decode: got {decode!r}, expected one of {DECODES}")
        if isinstance(memory, bool) or not isinstance(memory, int) or memory < 0:
            raise ValueError(f"memory: got {memory!r}, expected an integer >= 0")
        if memory and decode == "peaks":
            raise ValueError("memory: refutes the points of a cover; got decode='peaks', "
                             "expected decode 'interval' or 'cover' with memory > 0")
        _check_nonnegative("refute_tol", refute_tol)
        _check_nonnegative("refute_slack", refute_slack)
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
        ``memory``, less the points the last decisions' readings rule out, module
        docstring, 1c)."""
        if self.decode == "peaks":
            return _seen(state[self.lidar], self.max_dist)
        if self._cached is not None and torch.equal(self._cached[0], state):
            return self._cached[1]       # the planner scores the same decision again
        cover = _decoded(state[self.lidar], self.max_dist, self.decode)
        if self.memory:
            self._follow(state)
            if self._past and cover.shape[0]:
                kept = cover[~self.refuted(cover)]
                cover = torch.cat((_seen(state[self.lidar], self.max_dist), kept))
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


class LidarReward(_Reckoner):
    """Goal1's reward of predicted plans from the start state's goal lidar (module
    docstring, 4): ``goal_radius`` the goal's radius, ``goal_bonus`` the reward of an env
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
        _check_nonnegative("goal_bonus", goal_bonus)
        check_positive("hazard_radius", hazard_radius)
        _check_nonnegative("route_penalty", route_penalty)
        check_positive("cell", cell)
        if not isinstance(route, bool):
            raise ValueError(f"route: got {route!r}, expected True or False")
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
            hazards = _decoded(state[self._hazards], self.max_dist, self.decode)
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
