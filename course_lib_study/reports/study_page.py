"""The study's section of docs/results.md, built from saved files only.

Inputs, all under ``docs/runs/study/`` (copied there by ``python -m course_lib_study page
--collect-study runs/study``):

* run folders (config.json, progress.csv, curves, and evaluation.json when the final
  model was evaluated again): the closed-loop rows, one per evaluated iteration
  (`course_lib_study.reports.closed_loop`), and the ``best`` and ``learned`` presets
  against the target (`course_lib_study.reports.target`; the same numbers as data in
  ``targets.json``, `study_targets`, written beside the runs by the page command);
* ``levers*.jsonl`` (the lever steps of ``sweeps/study.toml``): planner settings over
  the same fixed models of several training seeds, many episodes each
  (`course_lib_study.reports.levers`);
* ``planner_probe.jsonl``, ``model_probe.jsonl``, ``cost_models.json``,
  ``foresight.jsonl``, ``stalls.jsonl``, ``plans.jsonl``: what the study's scripts
  measured (`course_lib_study.reports.probes`);
* ``lessons.md``: the prose of what the study teaches (written by hand, and saying so).
"""

from __future__ import annotations

from pathlib import Path

from course_lib_study.reports.closed_loop import (
    SHOWN,
    closed_loop_rows,
    closed_loop_table,
    paired_lines,
    paired_rows,
    random_phase_lines,
    settings,
)
from course_lib_study.reports.levers import LEVER_GROUPS, lever_rows
from course_lib_study.reports.probes import probe_lines
from course_lib_study.reports.runs import continued_from, fork_record
from course_lib_study.reports.target import TARGET_RETURN, target_lines, target_rows


def study_runs(study: Path, baseline_runs: list[Path] = ()) -> list[Path]:
    """The runs the study section reads: ``baseline_runs`` (the page's probes), then
    every run folder in ``study``."""
    return [*baseline_runs, *sorted(p for p in Path(study).iterdir()
                                    if (p / "progress.csv").exists())]


def study_targets(study: Path, baseline_runs: list[Path] = ()) -> list[dict]:
    """`target_rows` of the runs the section reads (``targets.json``)."""
    return target_rows(study_runs(study, baseline_runs))


def study_section(study: Path, baseline_runs: list[Path] = ()) -> list[str]:
    """The markdown lines of the study section (empty when ``study`` does not exist)."""
    study = Path(study)
    if not study.is_dir():
        return []
    runs = study_runs(study, baseline_runs)
    parts = ["## The study: what it takes to solve Goal1 safely", "",
             "The closed-loop rows and the single-model probes are one training seed each, so "
             "read differences of a few goals or a few dozen cost as noise; the planner-lever "
             "table and the `best` preset's summary have three. Return, cost and goals per "
             "1000-step evaluation episode: mean ± "
             "standard deviation over the episodes (and the median cost, since a few "
             "episodes stuck in a hazard dominate the mean).", "",
             "### Closed loop", "",
             "SafeCarGoal1, except the runs named `point_...` (SafePointGoal1). The first "
             "iteration's model is fitted on random-action data only; every later one on "
             "that plus all MPC episodes so far (Algorithm 4).", "",
             *closed_loop_table(runs), ""]
    parts += paired_lines(runs)
    parts += random_phase_lines(runs)
    parts += target_lines(runs, study=study)
    parts += probe_lines(study)
    lessons = study / "lessons.md"
    if lessons.exists():
        parts += [lessons.read_text().strip(), ""]
    return parts


__all__ = ["LEVER_GROUPS", "SHOWN", "TARGET_RETURN", "closed_loop_rows", "continued_from",
           "fork_record", "lever_rows", "paired_rows", "settings", "study_runs",
           "study_section", "study_targets", "target_lines", "target_rows"]
