"""The CMDP step contract shared by every environment of the course (thesis 1.1): a reward
*and* a separate safety cost each step, in the Safety-Gymnasium convention::

    reset(seed=None, options=None) -> (obs, info)
    step(action) -> (obs, reward, cost, terminated, truncated, info)

`GymnasiumAdapter` turns such an env into a plain `gymnasium.Env` (the 5-tuple, with the
cost in ``info["cost"]``), so that Gymnasium's checker and stable-baselines3 work unchanged.
"""

from __future__ import annotations

import abc
from typing import Any

import gymnasium
import numpy as np

from course_lib.validation import check_int, check_optional


class CMDPEnv(abc.ABC):
    """Base class of a CMDP with the 6-tuple step: subclasses set ``observation_space``
    and ``action_space`` (Gymnasium spaces) and implement ``reset`` and ``step``."""

    metadata: dict[str, Any] = {"render_modes": []}
    render_mode: str | None = None
    observation_space: gymnasium.spaces.Space
    action_space: gymnasium.spaces.Space

    @abc.abstractmethod
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: ``(obs, info)``."""

    @abc.abstractmethod
    def step(self, action):
        """One step: ``(obs, reward, cost, terminated, truncated, info)``."""

    def render(self):
        return None

    def close(self) -> None:
        return None

    @property
    def unwrapped(self) -> CMDPEnv:
        return self

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def check_seed(seed) -> int | None:
    """The seed every env's ``reset`` takes: None or an integer >= 0 (numpy integers too,
    not True); anything else is a one-line ValueError that names it."""
    return check_optional(check_int, "seed", seed, 0)


def check_action(action, shape: tuple[int, ...], low, high) -> np.ndarray:
    """The action as float64 of ``shape``, clipped to the bounds as Safety Gym does
    (ValueError for a wrong shape or a non-finite entry)."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"action: could not be read as numbers ({action!r}); "
                         f"expected an array of shape {shape}") from err
    if a.shape != shape:
        if a.size == int(np.prod(shape)) and a.ndim <= 2:
            a = a.reshape(shape)
        else:
            raise ValueError(f"action: got shape {a.shape}, expected {shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action: got non-finite values {a.tolist()}; expected finite numbers")
    return np.clip(a, low, high)


class GymnasiumAdapter(gymnasium.Env):
    """Expose a CMDP as a standard Gymnasium env: cost moves into ``info["cost"]``."""

    def __init__(self, cmdp: CMDPEnv):
        self.cmdp = cmdp
        self.observation_space = cmdp.observation_space
        self.action_space = cmdp.action_space
        self.metadata = dict(getattr(cmdp, "metadata", {}))
        self.render_mode = getattr(cmdp, "render_mode", None)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed)  # before Gymnasium's own check, which words it differently
        super().reset(seed=seed)
        return self.cmdp.reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, cost, terminated, truncated, info = self.cmdp.step(action)
        info = {**info, "cost": float(cost)}
        return obs, float(reward), bool(terminated), bool(truncated), info

    def render(self):
        return self.cmdp.render()

    def close(self):
        self.cmdp.close()

    def __getattr__(self, name):
        # Everything else (layout, pose, snapshot, ...) is the CMDP's.
        if name.startswith("_") or name == "cmdp":
            raise AttributeError(name)
        return getattr(self.cmdp, name)
