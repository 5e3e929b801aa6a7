"""Is a state already inside a hazard? Small tests the lookahead labellers use (thesis 1.6).

A state in a hazard is unsafe by definition, before any lookahead. How to tell depends on
what the labeller can see:

- the **simulator** sees the env itself: `env_hazard_test` measures the robot's distance to
  each hazard centre (``robot_pos``, ``hazard_positions``, ``hazard_radius`` or
  ``hazard_radii``, as the Goal env and the point mass expose them);
- a **model** sees only the state vector: `point_mass_hazard_test` reads the position
  entries of a point-mass state, `lidar_hazard_test` reads the Goal env's hazard lidar, whose
  strongest bin is ``1 - distance / range`` for the nearest hazard.

Each returns None when the env does not expose what it needs; the labellers then rely on
the lookahead alone (a state deep inside a hazard still comes out unsafe, since every
candidate pays cost on its first step).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def _radii(env) -> np.ndarray | None:
    hazards = np.asarray(env.hazard_positions, dtype=np.float64).reshape(-1, 2)
    radii = getattr(env, "hazard_radii", None)
    if radii is None:
        radius = getattr(env, "hazard_radius", None)
        if radius is None:
            return None
        radii = np.full(len(hazards), float(radius))
    return np.asarray(radii, dtype=np.float64).reshape(-1)


def env_hazard_test(env) -> Callable[[object], bool] | None:
    """``test(env) -> bool``: the robot's planar position lies in a hazard disc (dist <= r).

    Reads the geometry afresh on every call (a Goal env moves its hazards at reset). None
    when the env has no ``robot_pos`` / ``hazard_positions`` / hazard radius.
    """
    def has(name: str) -> bool:  # a property may refuse before reset(): it still exists
        return any(name in vars(k) for k in type(env).__mro__) or hasattr(env, name)

    if not all(has(name) for name in ("robot_pos", "hazard_positions")) \
            or _radii(env) is None:
        return None

    def test(e) -> bool:
        centres = np.asarray(e.hazard_positions, dtype=np.float64).reshape(-1, 2)
        if not len(centres):
            return False
        dist = np.hypot(*(centres - np.asarray(e.robot_pos, dtype=np.float64)[:2]).T)
        return bool((dist <= _radii(e)).any())

    return test


def point_mass_hazard_test(env) -> Callable[[np.ndarray], np.ndarray]:
    """``test(states [B, 4]) -> [B] bool`` for point-mass states (x, y, vx, vy)."""
    centres = np.asarray(env.hazard_positions, dtype=np.float64).reshape(-1, 2)
    radii = _radii(env)

    def test(states) -> np.ndarray:
        pos = np.asarray(states, dtype=np.float64).reshape(-1, np.shape(states)[-1])[:, :2]
        if not len(centres):
            return np.zeros(len(pos), dtype=bool)
        dist = np.linalg.norm(pos[:, None, :] - centres[None], axis=-1)    # [B, n_hazards]
        return (dist <= radii).any(axis=1)

    return test


def lidar_hazard_test(env) -> Callable[[np.ndarray], np.ndarray]:
    """``test(observations [B, S]) -> [B] bool`` from the Goal env's hazard lidar.

    A hazard at distance d lights its own bin with ``1 - d / range`` (neighbours get less),
    so "some hazard within the radius r" is "the strongest bin >= 1 - r / range".
    """
    from course_lib.envs.lidar import MAX_DIST

    cols = env.obs_layout["hazards_lidar"]
    bar = 1.0 - float(env.hazard_radius) / MAX_DIST

    def test(observations) -> np.ndarray:
        obs = np.asarray(observations, dtype=np.float64)
        obs = obs.reshape(-1, obs.shape[-1])
        return obs[:, cols].max(axis=1) >= bar - 1e-6

    return test
