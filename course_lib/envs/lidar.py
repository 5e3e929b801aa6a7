"""Safety Gym's pseudo-lidar, vectorised (thesis 3.1; the rule: docs/goal1.md, "Pseudo-lidar").

Not ray casting: each object lights the bin of the robot-frame angle it lies at, with a
strength falling linearly from 1 at the robot to 0 at the range limit, and leaks into the
two neighbouring bins in proportion to where it sits in its bin ("aliasing").
"""

from __future__ import annotations

import numpy as np

N_BINS = 16
MAX_DIST = 3.0


def pseudo_lidar(objects_xy: np.ndarray, robot_pos: np.ndarray, robot_xmat: np.ndarray,
                 group_sizes: tuple[int, ...], *, n_bins: int = N_BINS,
                 max_dist: float = MAX_DIST) -> np.ndarray:
    """Lidar readings ``[len(group_sizes), n_bins]`` for groups of objects at once:
    objects_xy ``[n, 2]`` world positions grouped contiguously (goal, then hazards, then
    vases); robot_pos: 3-D; robot_xmat: its 3x3 rotation (body to world)."""
    out = np.zeros((1, len(group_sizes) * n_bins))
    objects = np.asarray(objects_xy, dtype=np.float64).reshape(-1, 2).T[None].copy()
    Lidar(tuple(group_sizes), out, 0, objects, np.asarray(robot_pos, np.float64)[None],
          np.asarray(robot_xmat, np.float64)[None], n_bins=n_bins, max_dist=max_dist)()
    return out.reshape(len(group_sizes), n_bins)


class Lidar:
    """`pseudo_lidar` for N robots at once, bound to its arrays (the envs' lidars, every
    step): ``objects [N, 2, n]`` (a row of x, a row of y), ``robot_pos [N, 3]`` and
    ``robot_xmat [N, 3, 3]`` are read at each call, which writes columns
    ``start:start + len(group_sizes) * n_bins`` of ``out`` (``[N, width]``, C-contiguous).
    Buffers and views are made once, here, so that a call is a fixed run of numpy calls
    whose operands have one shape or are 0-d: on arrays this small, numpy's cost is per call,
    and broadcasting or Python scalars make a call about twice as dear. ``upright=True``
    (a robot that cannot tilt: entries (2, 0) and (2, 1) of its rotation are exactly 0)
    skips the term of the robot's height, which is then exactly 0."""

    def __init__(self, group_sizes: tuple[int, ...], out: np.ndarray, start: int,
                 objects: np.ndarray, robot_pos: np.ndarray, robot_xmat: np.ndarray, *,
                 n_bins: int = N_BINS, max_dist: float = MAX_DIST, upright: bool = False):
        if out.ndim != 2 or not out.flags.c_contiguous:
            raise ValueError(f"out: got shape {out.shape}, expected a C-contiguous [N, width]")
        N, n, nb = out.shape[0], sum(group_sizes), n_bins
        self._n, self.n_bins, self.max_dist, self.upright = n, n_bins, max_dist, upright
        self._region = out[:, start:start + len(group_sizes) * n_bins]
        self._flat = out.reshape(-1)  # a view
        self._k, self._nb = np.array(n_bins / (2.0 * np.pi)), np.array(float(n_bins))
        self._one, self._zero = np.array(1.0), np.array(0.0)
        self._max, self._inv = np.array(float(max_dist)), np.array(1.0 / max_dist)
        # Object i of robot r in bin b reads column (r * n + i) * (nb + 1) + b of _table:
        # the flat indices in out of the bin, the next and the previous bin, then the bin
        # itself (the remainder can round up to nb, which is bin 0) as a float64's bits, which
        # _bin reads as a float (a subtraction of floats is cheaper than one of mixed types).
        b = np.arange(nb + 1)
        group = np.repeat(np.arange(len(group_sizes)), group_sizes)
        base = np.arange(N)[:, None] * out.shape[1] + start + group * nb
        cols = np.stack([b % nb, (b + 1) % nb, (b - 1) % nb])
        own = (b % nb).astype(np.float64).view(np.int64)
        self._table = np.concatenate([base[None, :, :, None] + cols[:, None, None],
                                      np.broadcast_to(own, (1, N, n, nb + 1))]).reshape(4, -1)
        self._offset = (np.arange(N * n) * (nb + 1)).reshape(N, n)
        self._ox, self._oy = objects[:, 0], objects[:, 1]
        self._px, self._py, self._pz = (robot_pos[:, i:i + 1] for i in range(3))
        self._m2, self._z2 = robot_xmat[:, :2, :2], robot_xmat[:, 2, :2]
        rel, ego, self._zc = np.zeros((N, 2, n)), np.zeros((N, 2, n)), np.zeros((N, 2))
        self._rel, self._ego = rel.transpose(0, 2, 1), ego.transpose(0, 2, 1)  # [N, n, 2]
        self._rx, self._ry, self._ex, self._ey = rel[:, 0], rel[:, 1], ego[:, 0], ego[:, 1]
        self._zx, self._zy = self._zc[:, 0:1], self._zc[:, 1:2]
        self._dist, self._angle = np.zeros((N, n)), np.zeros((N, n))
        self._bins, self._at = np.zeros((N, n), np.int64), np.zeros((4, N * n), np.int64)
        self._flat_bins = self._bins.reshape(-1)
        self._bin = self._at[3].view(np.float64).reshape(N, n)
        # The values for the bin, the next and the previous one: s, alias * s, (1 - alias) * s,
        # and where they go; flat (numpy's ufunc.at is quickest in 1-D).
        vals = np.zeros((3, N, n))
        self._s, self._alias, self._rest = vals
        self._scatter, self._vals = self._at[:3].reshape(-1), vals.reshape(-1)
        if N == 1:  # the same without the leading axis (0-d for one number): cheaper calls
            for name, a in list(vars(self).items()):
                if isinstance(a, np.ndarray) and a.ndim > 1 and a.shape[0] == 1:
                    setattr(self, name, a[0].reshape(()) if a.shape == (1, 1) else a[0])

    def __call__(self) -> None:
        self._region.fill(0.0)
        if not self._n:
            return
        ex, ey, dist, angle, s, alias, rest = (self._ex, self._ey, self._dist, self._angle,
                                               self._s, self._alias, self._rest)
        np.subtract(self._ox, self._px, out=self._rx)  # the robot-frame position
        np.subtract(self._oy, self._py, out=self._ry)
        np.matmul(self._rel, self._m2, out=self._ego)
        if not self.upright:  # the robot's height seen through its tilt
            np.multiply(self._pz, self._z2, out=self._zc)
            np.subtract(ex, self._zx, out=ex)
            np.subtract(ey, self._zy, out=ey)
        np.hypot(ex, ey, out=dist)
        np.arctan2(ey, ex, out=angle)
        np.multiply(angle, self._k, out=angle)
        np.remainder(angle, self._nb, out=angle)  # the angle in bins, in [0, nb]
        self._bins[...] = angle  # truncated, as astype
        np.add(self._bins, self._offset, out=self._bins)
        self._table.take(self._flat_bins, 1, self._at)
        np.subtract(angle, self._bin, out=alias)
        np.subtract(self._one, alias, out=rest)
        np.subtract(self._max, dist, out=s)
        np.maximum(s, self._zero, out=s)
        np.multiply(s, self._inv, out=s)  # the strength
        np.multiply(alias, s, out=alias)
        np.multiply(rest, s, out=rest)
        np.maximum.at(self._flat, self._scatter, self._vals)  # readings are >= 0: max from 0
