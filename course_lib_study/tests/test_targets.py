"""The presets against the study's target as data: `target_rows`, the committed
docs/runs/study/targets.json and the page command that writes and checks it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from course_lib.mpc.loop import train
from course_lib.mpc.runfolder import read_progress
from course_lib_study import StudyConfig, make_config
from course_lib_study.fork import fork
from course_lib_study.reports.results_page import page_targets, targets_differences
from course_lib_study.reports.study_page import study_runs
from course_lib_study.reports.target import is_preset, target_lines, target_rows

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "docs" / "runs"
CAR, POINT = "course_lib/SafeCarGoal1-v0", "course_lib/SafePointGoal1-v0"
KEYS = {"preset", "env", "seeds", "episodes", "env_steps", "return_mean", "return_se",
        "cost_mean", "cost_se", "goals_mean", "wall_hours", "target_return", "target_cost",
        "target_env_steps", "target_hours", "target_seeds", "met", "runs", "se_over"}
NUMBERS = ("env_steps", "return_mean", "return_se", "cost_mean", "cost_se", "goals_mean",
           "wall_hours")


def last_eval(run) -> list[dict]:
    """The last iteration's evaluation episodes, read straight from progress.csv."""
    rows = [r for r in read_progress(run) if r["phase"] == "eval"]
    return [r for r in rows if r["iteration"] == max(x["iteration"] for x in rows)]


def seed_means(runs, key="ep_return") -> np.ndarray:
    return np.asarray([np.mean([r[key] for r in last_eval(run)]) for run in runs])


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """CI-size runs of the ``learned`` preset on the Car: two seeds, the first continued
    unchanged by a fork (which stands in for it), the second forked with a change (a probe,
    not a run of the preset), and a copy of the second that has not finished."""
    study = tmp_path_factory.mktemp("study")
    quiet = lambda line: None  # noqa: E731
    for seed in (0, 1):
        cfg = make_config("learned", mode="ci", env_id=CAR, random_episodes=4, verbose=False,
                          eval_episodes=3, seed=seed)
        train(cfg, out=study / f"learned_car_s{seed}", log=quiet)
    for name, source, at, changes in (("learned_car_more_s0", "learned_car_s0", 2,
                                       {"iterations": 3}),
                                      ("learned_car_h3_s1", "learned_car_s1", 1,
                                       {"horizon": 3})):
        fork(study / source, study / name, at, **changes)
        train(out=study / name, resume=True, log=quiet, config_class=StudyConfig)
    shutil.copytree(study / "learned_car_s1", study / "learned_car_s2")
    (study / "learned_car_s2" / "summary.json").unlink()  # written last: not finished
    return study


def test_rows_from_the_committed_runs_agree_with_the_page_and_targets_json():
    path, data = page_targets(RUNS)
    rows = data["rows"]
    assert path == RUNS / "study" / "targets.json"
    assert [(r["preset"], r["env"]) for r in rows] == [("best", CAR), ("best", POINT),
                                                        ("learned", CAR), ("learned", POINT)]
    assert all(set(r) == KEYS for r in rows)
    assert targets_differences(RUNS) == []  # the committed file is what the runs give
    assert json.loads(path.read_text())["rows"] == rows
    car = rows[0]
    assert car["runs"] == ["car_best_lidar_s0", "car_best_lidar_s1", "car_best_lidar_s2"]
    assert car["seeds"] == [0, 1, 2] and car["episodes"] == [10, 10, 10]
    means = seed_means([RUNS / "study" / r for r in car["runs"]])
    assert car["return_mean"] == round(means.mean(), 4)
    assert car["se_over"] == "seeds"
    assert car["return_se"] == round(means.std(ddof=1) / np.sqrt(3), 4)
    # the page's lines say the same
    probes = sorted(p for p in RUNS.glob("probe_*") if (p / "summary.json").exists())
    text = "\n".join(target_lines(study_runs(RUNS / "study", probes), study=RUNS / "study"))
    for row in rows:
        name = row["env"].split("/")[-1]
        for run in row["runs"]:
            ep = last_eval(RUNS / "study" / run)
            assert f"`{run}`" in text and f"return {np.mean([e['ep_return'] for e in ep]):.2f}," \
                in text
        if len(row["seeds"]) >= 2:
            assert (f"* {name}, {len(row['seeds'])} training seeds: return "
                    f"{row['return_mean']:.2f} ±") in text
            line = text[text.index(f"* {name}, {len(row['seeds'])} training seeds"):]
            verdict = line.splitlines()[0].split("Target on the seeds' mean: ")[1]
            assert verdict == ("met." if row["met"] else "not met.")
        if not row["seeds"]:
            assert all(row[k] is None for k in NUMBERS) and row["met"] is False
    if not rows[2]["seeds"] and not rows[3]["seeds"]:
        assert "counted the same way: none of its runs is committed yet." in text
    assert "docs/runs/study/targets.json" in text


def test_a_finished_learned_run_gives_a_learned_row(learned, monkeypatch):
    runs = study_runs(learned)
    cfg = make_config("learned", mode="ci", env_id=CAR, random_episodes=4, verbose=False)
    assert is_preset(cfg, "learned", "ci") and not is_preset(cfg, "learned")
    assert not is_preset(cfg, "best", "ci")
    rows = target_rows(runs, mode="ci")
    assert [(r["preset"], r["env"]) for r in rows] == [("best", CAR), ("best", POINT),
                                                        ("learned", CAR), ("learned", POINT)]
    row = rows[2]
    # the continued fork stands in for its source; the probe fork and the unfinished run
    # are left out
    assert row["runs"] == ["learned_car_more_s0", "learned_car_s1"]
    assert row["seeds"] == [0, 1] and row["episodes"] == [3, 3]
    means = seed_means([learned / r for r in row["runs"]])
    assert row["se_over"] == "seeds"
    assert row["return_mean"] == round(means.mean(), 4)
    assert row["return_se"] == round(means.std(ddof=1) / np.sqrt(2), 4)
    costs = seed_means([learned / r for r in row["runs"]], "ep_cost")
    assert row["cost_se"] == round(costs.std(ddof=1) / np.sqrt(2), 4)
    assert row["env_steps"] == max(r["env_steps"] for run in row["runs"]
                                   for r in read_progress(learned / run))
    hours = max(r["wall_s"] for run in row["runs"] for r in read_progress(learned / run))
    assert row["wall_hours"] == round(hours / 3600, 4)
    assert row["met"] is False  # a return of 20 is out of reach in 60-step episodes
    easy = target_rows(runs, {CAR: -1e9}, mode="ci")[1]
    assert easy["preset"] == "learned" and easy["met"] is False  # 2 seeds; it asks for 3
    from course_lib_study.reports import target

    monkeypatch.setattr(target, "TARGET_SEEDS", 2)
    easy = target_rows(runs, {CAR: -1e9}, mode="ci")[1]
    assert easy["target_seeds"] == 2 and easy["met"] is (easy["cost_mean"] <= 5.0)
    for other in (rows[0], rows[1], rows[3]):  # no best run, no Point run
        assert other["seeds"] == [] and other["return_mean"] is None and not other["met"]
    # the same runs are no runs of the preset as `make_config` gives it interactively
    assert all(r["seeds"] == [] for r in target_rows(runs))
    # one seed: the standard error is over its evaluation episodes
    one = target_rows([learned / "learned_car_s1"], mode="ci")[2]
    ep = np.asarray([r["ep_return"] for r in last_eval(learned / "learned_car_s1")])
    assert one["seeds"] == [1] and one["se_over"] == "episodes"
    assert one["return_se"] == round(ep.std(ddof=1) / np.sqrt(3), 4)
    # the page's lines: each run, the in-progress one named, the mean over the seeds
    text = "\n".join(target_lines(runs, {CAR: -1e9}, mode="ci"))
    assert ("* `learned_car_more_s0` (`learned_car_s0` continued unchanged) "
            "(SafeCarGoal1-v0): return") in text
    assert "* `learned_car_s2`: in progress, so not counted below" in text
    assert f"* SafeCarGoal1-v0, 2 training seeds: return {easy['return_mean']:.2f} ±" in text
    assert "learned_car_h3_s1" not in text and "none of its runs" not in text
    assert target_lines([], {CAR: -1e9}, mode="ci") == []


def test_page_writes_targets_json_and_check_fails_when_it_is_stale(tmp_path, capsys):
    from course_lib_study.cli import main

    study = tmp_path / "docs" / "runs" / "study"
    for run in ("car_best_lidar_s0", "car_best_lidar_s1", "point_best_route_s0"):
        shutil.copytree(RUNS / "study" / run, study / run)
    assert main(["page", "--root", str(tmp_path)]) == 0
    path = study / "targets.json"
    rows = json.loads(path.read_text())["rows"]
    assert rows[0]["runs"] == ["car_best_lidar_s0", "car_best_lidar_s1"]
    assert rows[1]["seeds"] == [0] and rows[2]["seeds"] == []
    before = path.read_bytes()
    assert main(["page", "--root", str(tmp_path)]) == 0
    assert path.read_bytes() == before  # stable across rebuilds
    capsys.readouterr()
    assert main(["page", "--root", str(tmp_path), "--check"]) == 0
    assert "targets.json: up to date" in capsys.readouterr().out
    data = json.loads(before)
    data["rows"][0]["return_mean"] += 1
    path.write_text(json.dumps(data, indent=2, sort_keys=True))
    assert main(["page", "--root", str(tmp_path), "--check"]) == 1
    out = capsys.readouterr().out
    assert f"{path}: out of date" in out and "results.md: out of date" not in out
    path.unlink()
    assert main(["page", "--root", str(tmp_path), "--check"]) == 1
    assert f"{path}: out of date" in capsys.readouterr().out
    assert not path.exists()  # the check writes nothing
    # a new finished run of the preset makes the committed file stale
    assert main(["page", "--root", str(tmp_path)]) == 0
    shutil.copytree(RUNS / "study" / "car_best_lidar_s2", study / "car_best_lidar_s2")
    assert main(["page", "--root", str(tmp_path), "--check"]) == 1
    assert f"{path}: out of date" in capsys.readouterr().out
