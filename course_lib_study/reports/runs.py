"""Reading saved run folders for the pages: a run's settings by their flat names, what a
fork changed, JSON-lines files and the means the tables print.

Run folders come in three forms, and every page reads them the same way: the flat
config.json of runs made before the study had its own package, the grouped one of a
core run (``kind: course_lib``: a study run with every lever off) and the grouped one
of a study run (``kind: course_lib_study``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from course_lib.mpc.config import RunConfig
from course_lib.mpc.runfolder import read_json
from course_lib_study.config import StudyConfig


def as_study_config(config) -> StudyConfig:
    """A `StudyConfig` from a config object or a config.json dict of any form."""
    if isinstance(config, StudyConfig):
        return config
    data = config.to_dict() if isinstance(config, RunConfig) else dict(config)
    return StudyConfig.from_dict(data)  # a core run reads as the study with no lever set


def run_config(run) -> StudyConfig:
    """The settings of the run folder ``run``."""
    return as_study_config(read_json(Path(run) / "config.json"))  # the core's one reader


def _plain(value):
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def flat_settings(config) -> dict:
    """Every setting of ``config`` (an object or a config.json dict) by its flat name,
    tuples as lists (as config.json holds them)."""
    config = as_study_config(config)
    return {name: _plain(config.get(name)) for name in config.flat_names()}


def fork_record(run) -> dict | None:
    """A fork's ``fork.json`` (`course_lib_study.fork`) with ``changes`` less the number
    of iterations, which only says how far the fork went on; None if ``run`` is no fork."""
    path = Path(run) / "fork.json"
    if not path.exists():
        return None
    record = json.loads(path.read_text())
    return {**record, "changes": {k: v for k, v in record["changes"].items()
                                  if k != "iterations"}}


def continued_from(run) -> str | None:
    """The source's name if ``run`` is a fork that changed nothing but the number of
    iterations (the same run continued), else None."""
    record = fork_record(run)
    return None if record is None or record["changes"] else Path(record["source"]).name


def read_jsonl(path) -> list[dict]:
    return [json.loads(x) for x in Path(path).read_text().splitlines() if x.strip()]


def episode_means(rows) -> dict:
    """Mean and standard deviation of return, cost and goals over episode rows, and the
    median cost."""
    out = {}
    for key in ("ep_return", "ep_cost", "goals"):
        values = np.asarray([r[key] for r in rows], dtype=np.float64)
        out[key], out[key + "_std"] = float(values.mean()), float(values.std())
        if key == "ep_cost":
            out["cost_median"] = float(np.median(values))
    return out


def format_means(row: dict) -> str:
    """The return, cost and goals cells of an `episode_means` row."""
    return (f"{row['ep_return']:.2f} ± {row['ep_return_std']:.2f} | {row['ep_cost']:.1f} ± "
            f"{row['ep_cost_std']:.1f} (median {row['cost_median']:.0f}) | {row['goals']:.1f}")


def settings_text(changes: dict) -> str:
    """``k=v, k=v`` (``none`` for no change)."""
    return ", ".join(f"{k}={v}" for k, v in changes.items()) or "none"
