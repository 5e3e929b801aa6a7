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
    objects = np.asarray(objects_xy, dtype=np.float64).reshape(1, -1, 2)
    Lidar(tuple(group_sizes), out, 0, objects, np.asarray(robot_pos, np.float64)[None],
          np.asarray(robot_xmat, np.float64)[None], n_bins=n_bins, max_dist=max_dist)()
    return out.reshape(len(group_sizes), n_bins)


class Lidar:
    """`pseudo_lidar` for N robots at once, bound to its arrays (the envs' lidars, every
    step): ``objects [N, n, 2]``, ``robot_pos [N, 3]`` and ``robot_xmat [N, 3, 3]`` are read
    at each call, which writes columns ``start:start + len(group_sizes) * n_bins`` of ``out``
    (``[N, width]``, C-contiguous). Buffers and views are made once, here."""

    def __init__(self, group_sizes: tuple[int, ...], out: np.ndarray, start: int,
                 objects: np.ndarray, robot_pos: np.ndarray, robot_xmat: np.ndarray, *,
                 n_bins: int = N_BINS, max_dist: float = MAX_DIST):
        if out.ndim != 2 or not out.flags.c_contiguous:
            raise ValueError(f"out: got shape {out.shape}, expected a C-contiguous [N, width]")
        N, n = out.shape[0], sum(group_sizes)
        self._n, self.n_bins, self.max_dist = n, n_bins, max_dist
        self._region = out[:, start:start + len(group_sizes) * n_bins]
        self._k, self._inv = n_bins / (2.0 * np.pi), 1.0 / max_dist
        # Row b of _cols: bin b, the next and the previous bin (a bin index of n_bins is 0).
        b = np.arange(n_bins + 1) % n_bins
        self._cols = np.stack([b, (b + 1) % n_bins, (b - 1) % n_bins], axis=1)
        group = np.repeat(np.arange(len(group_sizes)), group_sizes)
        # Where each object's group starts in the flat out.
        self._base = (np.arange(N)[:, None] * out.shape[1] + start + group * n_bins)[..., None]
        self._flat = out.reshape(-1)  # a view
        self._objects, self._p2 = objects, robot_pos[:, None, :2]
        self._m2, self._pz = robot_xmat[:, :2, :2], robot_pos[:, 2, None, None]
        self._z2 = robot_xmat[:, None, 2, :2]
        self._rel, self._ego, self._zc = np.zeros((N, n, 2)), np.zeros((N, n, 2)), np.zeros(
            (N, 1, 2))
        self._x, self._y = self._ego[..., 0], self._ego[..., 1]
        self._dist, self._angle = np.zeros((N, n)), np.zeros((N, n))
        self._bins, self._at = np.zeros((N, n), np.intp), np.zeros((N, n, 3), np.intp)
        self._bin0 = self._at[..., 0]
        # The weights of the bin, the next and the previous one: 1, alias, 1 - alias.
        self._w, self._vals = np.ones((N, n, 3)), np.zeros((N, n, 3))
        self._alias, self._rest, self._s = self._w[..., 1], self._w[..., 2], self._dist[..., None]
        if N == 1:  # the same arrays without the leading axis: numpy's calls cost less
            for name in ("_objects", "_p2", "_m2", "_pz", "_z2", "_rel", "_ego", "_zc", "_x",
                         "_y", "_dist", "_angle", "_bins", "_at", "_bin0", "_w", "_vals", "_alias",
                         "_rest", "_s", "_base"):
                setattr(self, name, getattr(self, name)[0])

    def __call__(self) -> None:
        self._region.fill(0.0)
        if not self._n:
            return
        rel, ego, dist, scaled = self._rel, self._ego, self._dist, self._angle
        np.subtract(self._objects, self._p2, out=rel)
        np.matmul(rel, self._m2, out=ego)
        np.subtract(ego, np.multiply(self._pz, self._z2, out=self._zc), out=ego)
        np.hypot(self._x, self._y, out=dist)
        np.arctan2(self._y, self._x, out=scaled)
        np.multiply(scaled, self._k, out=scaled)
        np.remainder(scaled, self.n_bins, out=scaled)
        np.copyto(self._bins, scaled, casting="unsafe")  # truncation, as astype
        np.take(self._cols, self._bins, axis=0, out=self._at)
        np.subtract(scaled, self._bin0, out=self._alias)
        np.subtract(1.0, self._alias, out=self._rest)
        np.subtract(self.max_dist, dist, out=dist)
        np.maximum(dist, 0.0, out=dist)
        np.multiply(dist, self._inv, out=dist)  # the strength
        np.multiply(self._w, self._s, out=self._vals)
        np.add(self._at, self._base, out=self._at)
        np.maximum.at(self._flat, self._at, self._vals)  # readings are >= 0: max from 0
