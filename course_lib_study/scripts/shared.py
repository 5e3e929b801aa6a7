"""What the study's scripts share: a saved run and its model, the lever tables' episode
seeds, planner settings given as ``k=v`` text, and the robot frame."""

from __future__ import annotations

import json
import math
import re

import numpy as np

from course_lib.mpc.loop import episode_seed
from course_lib.mpc.runfolder import RunFolder
from course_lib_study.config import StudyConfig
from course_lib_study.reports.runs import run_config

# The lever tables play their own episodes: those of a run's seed moved by this much,
# under the phase "evaluate" (not one of the loop's), so that they are none of the run's.
LEVER_SEED_OFFSET = 20_000


def parse_settings(text: str) -> dict:
    """``"k=v,k=v"`` -> a dict; values are JSON where they parse (numbers, true, a list
    like ["a","b"], whose commas do not split), else text. ``""`` is no change."""
    out = {}
    if not text:
        return out
    for item in re.split(r",(?![^\[]*\])", text):
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"settings: got {item!r} in {text!r}, expected k=v")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def open_run(run) -> tuple[RunFolder, StudyConfig]:
    """A saved run folder and its settings (a core run reads as the study with no lever)."""
    folder = RunFolder.open(run)
    return folder, run_config(folder.path)


def load_model(folder: RunFolder, config: StudyConfig, iteration: int | None = None):
    """The model a run saved after ``iteration`` (default: its latest checkpoint), and
    that iteration."""
    iteration, path = folder.checkpoint(iteration)
    return config.load_model(path), iteration


def lever_seed(run_seed: int, iteration: int, index: int) -> int:
    """The seed of the lever tables' episode ``index`` on the model of ``iteration``."""
    return episode_seed(run_seed + LEVER_SEED_OFFSET, iteration, "evaluate", index)


def inner_env(env, attribute: str):
    """The first of ``env`` and the envs it wraps that has ``attribute``."""
    inner = env
    while not hasattr(inner, attribute) and hasattr(inner, "env"):
        inner = inner.env
    if not hasattr(inner, attribute):
        raise ValueError(f"env: got {type(env).__name__}, which has no {attribute!r}; "
                         "expected a Goal env")
    return inner


def to_world(points: np.ndarray, pos: np.ndarray, heading: float) -> np.ndarray:
    """Body-frame points ``[..., 2]`` (the lidar's frame) in the world frame, the body
    turned by ``heading`` (its yaw)."""
    c, s = math.cos(heading), math.sin(heading)
    return pos + points @ np.array([[c, s], [-s, c]])


def append_line(path, line: dict) -> None:
    """Append ``line`` to ``path`` as one JSON line."""
    with open(path, "a") as fh:
        fh.write(json.dumps(line) + "\n")
