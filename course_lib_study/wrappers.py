"""`NearestReading`: the nearest object's lidar reading as one more state entry.

For each named lidar, the wrapper appends its largest bin, the proximity of the nearest
object of that kind, max(0, 3 - d) / 3 (the Goal env's lidar, docs/goal1.md). It is
computed from the observation alone, so the robot knows nothing it did not see; but it is
one smooth number, where the 16 bins it comes from jump as the robot turns. The study
measured why that matters: a learned model's one-step error on the largest hazard bin,
computed from its predicted bins, was 3-5 times the true change of that bin; a model that
predicts the reading itself as one more state entry does not have to get 16 bins right
to get the distance right.
"""

from __future__ import annotations

import gymnasium
import numpy as np

from course_lib.envs.wrappers import PassThrough


class NearestReading(PassThrough):
    """Append ``max(obs[lidar])`` for each name in ``lidars`` (keys of ``obs_layout``)
    to every observation. ``obs_layout`` gains ``"<kind>_nearest"`` (``hazards_lidar`` ->
    ``hazards_nearest``); other attributes pass through to the inner env."""

    def __init__(self, env, lidars):
        layout = getattr(env, "obs_layout", None)
        if layout is None:
            raise ValueError(f"env: got {type(env).__name__} without obs_layout, expected a "
                             "Goal env (its lidars are named in obs_layout)")
        names = [n.strip() for n in (lidars.split(",") if isinstance(lidars, str)
                                     else list(lidars))]
        bad = [n for n in names if n not in layout or not n.endswith("_lidar")]
        if not names or bad:
            lidar_names = sorted(k for k in layout if k.endswith("_lidar"))
            raise ValueError(f"lidars: got {lidars!r}, expected names from {lidar_names}")
        self.env = env
        self.lidars = tuple(names)
        self._slices = [layout[n] for n in names]
        n = env.observation_space.shape[0]
        self.obs_layout = dict(layout)
        for i, name in enumerate(names):
            self.obs_layout[name.removesuffix("_lidar") + "_nearest"] = slice(n + i, n + i + 1)
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (n + len(names),),
                                                      env.observation_space.dtype)
        self.action_space = env.action_space

    def observation(self, obs: np.ndarray) -> np.ndarray:
        """The observation with the nearest readings appended (a new array)."""
        extra = [obs[..., s].max(axis=-1, keepdims=True) for s in self._slices]
        return np.concatenate([obs, *extra], axis=-1)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self.observation(obs), info

    def step(self, action):
        obs, reward, cost, terminated, truncated, info = self.env.step(action)
        return self.observation(obs), reward, cost, terminated, truncated, info
