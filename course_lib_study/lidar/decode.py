"""Where the lidar shows objects, and where the plan takes the robot: the two geometric
steps that the lidar cost and the lidar reward share.

**Decoding** (`decode_lidar`; the lidar's formula is in docs/goal1.md, "Pseudo-lidar").
An object at planar distance d and robot-frame angle phi lights its bin b = floor(phi / w)
with strength s = (3 - d) / 3 and leaks a s into bin b + 1 and (1 - a) s into bin b - 1,
where a = phi / w - b is its place inside the bin. A bin that reads at least as much as
both its neighbours is taken to hold an object, at distance 3 (1 - s). Each neighbour
reads at least the leak (another object may light it more), so a lies in
``[1 - s_{b-1} / s, s_{b+1} / s]``; the midpoint of that interval, clipped to [0, 1], is
used. An isolated object comes back exactly. One that a nearer object hides, in its own
bin or the next, is not seen at all.

**Covering** (`cover_lidar`). Goal1's eight hazards can lie 0.36 m apart, so from a metre
away two of them often fall in neighbouring bins, and the farther one, reading less than
the nearer, makes no peak of its own. On Goal1's layouts the peaks find about 80% of the
hazards within 1 m (to within 0.1 m), and a planner that meets a missing one late has no
plan left that avoids it. Two facts of the formula turn the guess into a cover. (i) The
peak's place a is certain to lie in the interval above, because its leaks cannot exceed
what the neighbours read: the cover keeps the whole arc (``"interval"``; a single point
for an isolated object). (ii) An isolated object leaks exactly its own reading,
s_{b-1} + s_{b+1} = s_b, so an interval wider than a point means that a neighbour holds
more than the leak: another object, at that neighbour's own distance 3 (1 - s_j). A lit
bin with no peak beside it says the same. Within bin j such an object lies where its own
leaks fit what bin j's neighbours read (the same interval, with s_j; the side of a
brighter neighbour bounds nothing); where no place fits, bin j shows only a leak. The
cover adds that arc of each such bin (``"cover"``). It finds about 97% of the hazards
within 1 m (the interval alone 86%), at the price of arcs where nothing is: about 20% of
its points within 1.5 m lie farther than 0.3 m from every hazard.

**Dead reckoning** (`dead_reckon`, `reckon_with_heading`). The model predicts the whole
next observation, so the velocimeter (body-frame velocity) and the gyro (yaw rate) of
every predicted state are known. Integrating them with the trapezoid rule over each
planning step of ``dt`` seconds gives the robot's pose along the plan in the frame of the
start state, the frame the objects were decoded in. With ``heading="magnetometer"`` the
heading is read off each state's magnetometer instead (Goal1's field points along the
world's -y, which a robot turned by yaw reads as (-0.5 sin yaw, -0.5 cos yaw)). That is
exact on true states, where the integrated yaw rate is off by about 0.02 rad per planning
step on the Point, whose turn rate changes within a step; over 10 planning steps of true
states the reckoned position is then 3 mm off on the Point instead of 22 mm, and 13 mm on
the Car instead of 16.
"""

from __future__ import annotations

import math

import torch

from course_lib.validation import check_int, check_number, check_positive

DECODES = ("peaks", "interval", "cover")
HEADINGS = ("gyro", "magnetometer")


def decode_lidar(readings: torch.Tensor, max_dist: float = 3.0,
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """Object positions ``[..., B, 2]`` (robot frame) and a mask ``[..., B]`` of the bins
    judged to hold one, from pseudo-lidar readings ``[..., B]`` (see the module)."""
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
    ``[B]`` show may lie (see the module): each peak's arc over the whole interval
    its place in the bin can take, and (``hidden``), where the readings hold more than
    the peaks can leak, an arc over each bin that may hide another object. Arcs are
    sampled every ``spacing`` metres or closer; ``tol`` is how much wider than a point
    an interval must be to count as holding more than one object."""
    if readings.ndim != 1 or readings.shape[0] < 3:
        raise ValueError(f"readings: got shape {tuple(readings.shape)}, expected [B] with "
                         "at least 3 bins")
    check_positive("spacing", spacing)
    check_number("tol", tol, 0)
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


def peaks(readings: torch.Tensor, max_dist: float) -> torch.Tensor:
    """The objects a lidar's ``readings`` show: robot-frame positions ``[N, 2]``."""
    xy, found = decode_lidar(readings, max_dist)
    return xy[found]


def decoded(readings: torch.Tensor, max_dist: float, decode: str) -> torch.Tensor:
    """The hazards for ``decode`` (`DECODES`): one point per peak, or the cover's points."""
    if decode == "peaks":
        return peaks(readings, max_dist)
    return cover_lidar(readings, max_dist, hidden=decode == "cover")


class Reckoner:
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
        check_int("substeps", substeps, 1)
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
