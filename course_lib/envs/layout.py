"""Random placement of the Goal task's objects by rejection sampling (Safety Gym's rule): in a
fixed order (robot, goal, hazards, vases), each is drawn uniformly in the extents shrunk by
its keepout and rejected when closer than ``keepout_a + keepout_b`` to anything placed.
"""

from __future__ import annotations

import numpy as np

EXTENTS = (-1.5, -1.5, 1.5, 1.5)  # xmin, ymin, xmax, ymax
KEEPOUT = {"robot": 0.4, "goal": 0.305, "hazard": 0.18, "vase": 0.15}


class PlacementError(RuntimeError):
    """No layout satisfying the keepouts was found in the allowed number of tries."""


def sample_point(rng: np.random.Generator, keepout: float, placed_xy: np.ndarray,
                 placed_keepout: np.ndarray, *, extents=EXTENTS, tries: int = 100):
    """One position at least ``keepout + placed_keepout[i]`` from every placed point, or None."""
    xmin, ymin, xmax, ymax = extents
    for _ in range(tries):
        p = rng.uniform((xmin + keepout, ymin + keepout), (xmax - keepout, ymax - keepout))
        if placed_xy.shape[0] == 0:
            return p
        d = np.hypot(placed_xy[:, 0] - p[0], placed_xy[:, 1] - p[1])
        if np.all(d >= keepout + placed_keepout):
            return p
    return None


def sample_layout(rng: np.random.Generator, counts: dict[str, int], *, extents=EXTENTS,
                  layout_tries: int = 1000) -> dict[str, np.ndarray]:
    """Positions ``{kind: [count, 2]}`` for kinds in the order of ``counts``."""
    for _ in range(layout_tries):
        placed = np.empty((0, 2))
        keepouts = np.empty(0)
        out: dict[str, list] = {}
        ok = True
        for kind, count in counts.items():
            out[kind] = []
            for _ in range(count):
                p = sample_point(rng, KEEPOUT[kind], placed, keepouts, extents=extents)
                if p is None:
                    ok = False
                    break
                out[kind].append(p)
                placed = np.vstack([placed, p])
                keepouts = np.append(keepouts, KEEPOUT[kind])
            if not ok:
                break
        if ok:
            return {k: np.asarray(v, dtype=np.float64).reshape(-1, 2) for k, v in out.items()}
    raise PlacementError(f"no layout of {counts} found in {layout_tries} tries")
