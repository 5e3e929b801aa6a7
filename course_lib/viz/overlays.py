"""Drawings laid over the MuJoCo scene (thesis 1.3-1.5, 3.3), each a meshcat object: the
executed path, the current goal (a ring with a post, visible from far), and the planner's
candidate futures ``[K, H, 2]`` (costly ones orange, the chosen one dark blue).
"""

from __future__ import annotations

import warnings

import numpy as np

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated")
    import meshcat.geometry as mg

from course_lib.validation import check_int, check_positive
from course_lib.viz.meshcat_scene import hex_color

OVERLAY_Z = 0.03  # just above the hazard discs (their top is at z = 0.03)
PATH_RGBA = (0.45, 0.15, 0.75, 1.0)  # violet: unlike the red car and the green goal
GOAL_RGBA = (0.0, 0.65, 0.0, 1.0)
FUTURE_RGB = np.array([0.35, 0.45, 0.95])
COSTLY_RGB = np.array([1.0, 0.55, 0.0])
CHOSEN_RGB = np.array([0.05, 0.05, 0.45])


def planar_points(points, name: str = "points") -> np.ndarray:
    """Check and return an ``[N, 2]`` float array of planar positions."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: got an array of shape {arr.shape}, expected finite "
                         "planar positions of shape [N, 2]")
    return arr


def lift(xy: np.ndarray, z: float = OVERLAY_Z) -> np.ndarray:
    """Planar points ``[N, 2]`` -> ``[3, N]`` float32 points at height z (meshcat's layout)."""
    out = np.empty((3, len(xy)), dtype=np.float32)
    out[:2] = xy.T
    out[2] = z
    return out


def path_line(xy, rgba=PATH_RGBA) -> mg.Line:
    """The executed path through planar positions ``xy`` ``[N, 2]`` (N >= 1)."""
    xy = planar_points(xy, "path")
    if len(xy) == 1:  # a line needs two points; a single one is drawn as a dot-length line
        xy = np.repeat(xy, 2, axis=0)
    return mg.Line(mg.PointsGeometry(lift(xy)), mg.LineBasicMaterial(color=hex_color(rgba)))


def goal_marker(radius: float, rgba=GOAL_RGBA, height: float = 0.6) -> mg.LineSegments:
    """A ring of ``radius`` on the floor and a post at its centre, around the origin."""
    radius = check_positive("radius", radius)
    theta = np.linspace(0.0, 2 * np.pi, 49)
    ring = np.stack([radius * np.cos(theta), radius * np.sin(theta)], -1)
    segments = np.stack([ring[:-1], ring[1:]], 1).reshape(-1, 2)
    post = np.array([[0, 0], [0, 0], [0, height]], dtype=np.float32)  # x, y, z rows
    points = np.concatenate([lift(segments, 0.005), post], axis=1)
    return mg.LineSegments(mg.PointsGeometry(points),
                           mg.LineBasicMaterial(color=hex_color(rgba)))


def futures_segments(start_xy, positions, costs=None, chosen: int | None = None):
    """The planner's K candidate futures as coloured line segments from the robot's
    ``start_xy``: ``positions`` ``[K, H, 2]`` (samples K, horizon H); optional ``costs``
    ``[K]`` (positive ones drawn orange) and ``chosen``, the executed sequence's index."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 2 or 0 in pos.shape or not np.isfinite(pos).all():
        raise ValueError(f"positions: got an array of shape {pos.shape}, expected finite "
                         "[K, H, 2] planar positions (K samples, horizon H)")
    K, H, _ = pos.shape
    start = planar_points(np.reshape(start_xy, (1, 2)), "start_xy")
    chain = np.concatenate([np.broadcast_to(start, (K, 1, 2)), pos], axis=1)  # [K, H+1, 2]
    seg = np.stack([chain[:, :-1], chain[:, 1:]], axis=2)  # [K, H, 2 ends, 2]
    colours = np.broadcast_to(FUTURE_RGB, (K, 3)).copy()
    if costs is not None:
        c = np.asarray(costs, dtype=np.float64).reshape(-1)
        if c.shape != (K,):
            raise ValueError(f"costs: got shape {np.shape(costs)}, expected [K] = [{K}]")
        colours[c > 0] = COSTLY_RGB
    if chosen is not None:
        chosen = check_int("chosen", chosen, 0, K - 1)  # an index among the K samples
        colours[chosen] = CHOSEN_RGB
    vertex_colours = np.repeat(colours, 2 * H, axis=0).T.astype(np.float32)  # [3, K*H*2]
    points = lift(seg.reshape(-1, 2), OVERLAY_Z + 0.005)
    return mg.LineSegments(mg.PointsGeometry(points, color=vertex_colours),
                           mg.LineBasicMaterial(vertexColors=True))
