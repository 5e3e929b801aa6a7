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
                 max_dist: float = MAX_DIST, out: np.ndarray | None = None) -> np.ndarray:
    """Lidar readings ``[len(group_sizes), n_bins]`` (into ``out`` when given) for groups of
    objects at once: objects_xy ``[n, 2]`` world positions grouped contiguously (goal, then
    hazards, then vases); robot_pos: 3-D; robot_xmat: its 3x3 rotation (body to world)."""
    n_groups = len(group_sizes)
    if out is None:
        out = np.zeros((n_groups, n_bins))
    n = objects_xy.shape[0]
    if n == 0:
        out[:] = 0.0
        return out
    # Robot-frame coordinates, (p - robot) @ R with the objects on the floor (z = 0).
    ego = (objects_xy - robot_pos[:2]) @ robot_xmat[:2, :2] - robot_pos[2] * robot_xmat[2, :2]
    x, y = ego[:, 0], ego[:, 1]
    dist = np.hypot(x, y)
    scaled = np.arctan2(y, x) * (n_bins / (2.0 * np.pi)) % n_bins  # angle in bin units
    bins = scaled.astype(np.intp) % n_bins  # the modulo guards a rounding up to n_bins
    alias = scaled - bins  # where inside its bin the object sits, in [0, 1)
    strength = np.maximum(max_dist - dist, 0.0) * (1.0 / max_dist)
    contrib = np.zeros((n, n_bins))
    rows = np.arange(n)
    contrib[rows, bins] = strength
    contrib[rows, (bins + 1) % n_bins] = alias * strength
    contrib[rows, bins - 1] = (1.0 - alias) * strength  # index -1 wraps to the last bin
    if all(group_sizes):
        starts = [sum(group_sizes[:g]) for g in range(n_groups)]
        np.maximum.reduceat(contrib, starts, axis=0, out=out)
        return out
    out[:] = 0.0
    start = 0
    for g, size in enumerate(group_sizes):
        if size:
            out[g] = contrib[start:start + size].max(axis=0)
        start += size
    return out
