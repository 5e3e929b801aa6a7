"""Environment ids, Gymnasium registration and `course_lib.make`: ``gymnasium.make(id)`` gives
the standard 5-tuple env (cost in ``info["cost"]``), ``course_lib.make(id)`` the CMDP form
with the 6-tuple step.
"""

from __future__ import annotations

import importlib

import gymnasium

from course_lib.cmdp.base import GymnasiumAdapter
from course_lib.validation import check_choice

# id -> (entry point of the CMDP class, constructor kwargs, max_episode_steps)
_SPECS: dict[str, tuple[str, dict, int]] = {
    "course_lib/SafeCarGoal1-v0": ("course_lib.envs.goal:GoalEnv", {"robot": "car", "level": 1}, 1000),
    "course_lib/SafePointGoal1-v0": ("course_lib.envs.goal:GoalEnv", {"robot": "point", "level": 1}, 1000),
    "course_lib/SafeCarGoal0-v0": ("course_lib.envs.goal:GoalEnv", {"robot": "car", "level": 0}, 1000),
    "course_lib/SafePointGoal0-v0": ("course_lib.envs.goal:GoalEnv", {"robot": "point", "level": 0}, 1000),
    "course_lib/PointMass-v0": ("course_lib.envs.point_mass:PointMassEnv", {}, 200),
    "course_lib/Grid-v0": ("course_lib.cmdp.tabular:GridCMDP", {}, 200),
}
ENV_IDS = tuple(_SPECS)


def _load(entry: str):
    module, name = entry.split(":")
    return getattr(importlib.import_module(module), name)


def make(env_id: str, **kwargs):
    """Build the CMDP form (6-tuple step) of a registered env; kwargs override defaults."""
    check_choice("env_id", env_id, ENV_IDS)
    entry, defaults, _ = _SPECS[env_id]
    return _load(entry)(**{**defaults, **kwargs})


def _gymnasium_entry(cmdp_entry: str):
    def build(**kwargs):
        return GymnasiumAdapter(_load(cmdp_entry)(**kwargs))
    return build


def register_envs() -> None:
    """Register every id with Gymnasium (idempotent)."""
    for env_id, (entry, defaults, max_steps) in _SPECS.items():
        if env_id in gymnasium.registry:
            continue
        # The CMDP truncates itself at max_steps; Gymnasium's TimeLimit would do the same.
        gymnasium.register(id=env_id, entry_point=_gymnasium_entry(entry), kwargs=dict(defaults),
                           max_episode_steps=max_steps, disable_env_checker=False)
