"""`course_lib_study.scripts.planner_probe` (the study's lever tables): with
``--episode-seeds eval`` a saved run's model, played under its own settings, repeats the
run's own evaluation episodes exactly, so a planner change is measured on the episodes a
run with it would have played; the lever seeds are other episodes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from course_lib.mpc.loop import train
from course_lib.mpc.runfolder import read_progress
from course_lib_study import make_config
from course_lib_study.scripts import planner_probe


def _probe(run, out, *extra, in_process=True):
    argv = [str(run), "--iteration", "2", "--episodes", "1", "--out", str(out), *extra]
    if in_process:
        assert planner_probe.main(argv) == 0
    else:  # as a sweep file's step runs it
        subprocess.run([sys.executable, "-m", "course_lib_study.scripts.planner_probe",
                        *argv], check=True, capture_output=True)
    return [json.loads(line) for line in Path(out).read_text().splitlines()]


def test_eval_seeds_repeat_the_runs_own_evaluation(tmp_path, capsys):
    cfg = make_config("best", mode="ci", env_id="course_lib/PointMass-v0", threads=1,
                      verbose=False, progress=False)
    train(cfg, tmp_path / "run", log=lambda line: None)
    ev = [r for r in read_progress(tmp_path / "run")
          if r["phase"] == "eval" and r["iteration"] == 2]
    rows = _probe(tmp_path / "run", tmp_path / "eval.jsonl", "--episode-seeds", "eval",
                  in_process=False)
    assert rows[0]["episode_seeds"] == "eval" and rows[0]["set"] == {}
    got = rows[0]["episodes"][0]
    assert abs(got["ep_return"] - float(ev[0]["ep_return"])) < 1e-9
    assert got["ep_cost"] == float(ev[0]["ep_cost"])
    # the lever table's own seeds are other episodes; a row already there is skipped
    lever = _probe(tmp_path / "run", tmp_path / "lever.jsonl")[0]
    assert "episode_seeds" not in lever
    assert lever["episodes"][0]["ep_return"] != got["ep_return"]
    assert len(_probe(tmp_path / "run", tmp_path / "eval.jsonl", "--episode-seeds",
                      "eval")) == 1
    # a planner change is a row of its own
    changed = _probe(tmp_path / "run", tmp_path / "lever.jsonl", "--set", "horizon=3")
    assert [r["set"] for r in changed] == [{}, {"horizon": 3}]
