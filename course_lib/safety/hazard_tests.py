"""Is a state already inside a hazard (unsafe before any lookahead)? Tests for the
labellers of thesis 1.6: `env_hazard_test` for the simulator (the robot's distance to each
hazard centre), `point_mass_hazard_test` and `lidar_hazard_test` for a model, which sees only
the state vector. Without one, the lookahead alone decides (a state deep inside a hazard
still comes out unsafe: every candidate pays cost on its first step).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def hazard_radii(env) -> np.ndarray | None:
    """``[n]`` radii from ``hazard_radii`` or one ``hazard_radius`` (None when neither)."""
    hazards = np.asarray(env.hazard_positions, dtype=np.float64).reshape(-1, 2)
    radii = getattr(env, "hazard_radii", None)
    if radii is None:
        radius = getattr(env, "hazard_radius", None)
        if radius is None:
            return None
        radii = np.full(len(hazards), float(radius))
    return np.asarray(radii, dtype=np.float64).reshape(-1)


def env_hazard_test(env) -> Callable[[object], bool] | None:
    """``test(env) -> bool``: the robot's planar position lies in a hazard disc, read afresh
    each call (a Goal env moves its hazards at reset); None without ``robot_pos``,
    ``hazard_positions`` and ``hazard_radius`` or ``hazard_radii``."""
    def has(name: str) -> bool:  # a property may refuse before reset(): it still exists
        return any(name in vars(k) for k in type(env).__mro__) or hasattr(env, name)

    if not all(has(name) for name in ("robot_pos", "hazard_positions")) \
            or hazard_radii(env) is None:
        return None

    def test(e) -> bool:
        centres = np.asarray(e.hazard_positions, dtype=np.float64).reshape(-1, 2)
        if not len(centres):
            return False
        dist = np.hypot(*(centres - np.asarray(e.robot_pos, dtype=np.float64)[:2]).T)
        return bool((dist <= hazard_radii(e)).any())

    return test


def point_mass_hazard_test(env) -> Callable[[np.ndarray], np.ndarray]:
    """``test(states [B, 4]) -> [B] bool`` for point-mass states (x, y, vx, vy)."""
    centres = np.asarray(env.hazard_positions, dtype=np.float64).reshape(-1, 2)
    radii = hazard_radii(env)

    def test(states) -> np.ndarray:
        pos = np.asarray(states, dtype=np.float64).reshape(-1, np.shape(states)[-1])[:, :2]
        if not len(centres):
            return np.zeros(len(pos), dtype=bool)
        dist = np.linalg.norm(pos[:, None, :] - centres[None], axis=-1)    # [B, n_hazards]
        return (dist <= radii).any(axis=1)

    return test


def lidar_hazard_test(env) -> Callable[[np.ndarray], np.ndarray]:
    """``test(observations [B, S]) -> [B] bool`` from the Goal env's hazard lidar: a hazard at
    distance d lights its bin with ``1 - d / range``, so "within r" is "a bin >= 1 - r / range"."""
    from course_lib.envs.lidar import MAX_DIST

    cols = env.obs_layout["hazards_lidar"]
    bar = 1.0 - float(env.hazard_radius) / MAX_DIST

    def test(observations) -> np.ndarray:
        obs = np.asarray(observations, dtype=np.float64)
        obs = obs.reshape(-1, obs.shape[-1])
        return obs[:, cols].max(axis=1) >= bar - 1e-6

    return test
