"""The command line: train, evaluate, compare, demo; --help, one-line errors, kill and resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from course_lib.cli import main
from course_lib.mpc import read_progress

ROOT = Path(__file__).resolve().parents[1]
PM = "course_lib/PointMass-v0"
TINY = ["--env", PM, "--preset", "fast", "--iterations", "1", "--random-episodes", "2",
        "--eval-episodes", "1", "--max-episode-steps", "20", "--epochs", "1",
        "--hidden-sizes", "16,16", "--samples", "20", "--threads", "1", "--no-progress", "--quiet"]


def _cli(*args, env_extra=None, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", **(env_extra or {})}
    return subprocess.run([sys.executable, "-m", "course_lib", *args], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=240, **kw)


@pytest.mark.parametrize("command", ["train", "evaluate", "compare", "demo"])
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert "usage" in capsys.readouterr().out


@pytest.mark.parametrize("args, name", [
    (["train", "--horizon", "0"], "horizon"),
    (["train", "--samples", "many"], "--samples"),
    (["train", "--planner", "mppi"], "planner"),
    (["train", "--preset", "slow"], "--preset"),
    (["train", "--env", "nowhere"], "--env"),
    (["train", "--elites", "200", "--planner", "cem"], "elites"),
    (["train", "--resume"], "no run"),
    (["train", "--config", "/no/such/run"], "--config"),
    (["evaluate", "/no/such/run"], "no run"),
    (["compare", "/no/such/run", "--out", "c.png"], "progress.csv"),
    (["demo", "--seed", "x"], "--seed"),
])
def test_bad_values_give_one_line_and_exit_code_2(args, name, capsys, tmp_path):
    code = main([*args, "--out", str(tmp_path / "r")] if args[0] == "train" else args)
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("error:") and name in err, err
    assert "Traceback" not in err


def test_train_evaluate_compare_smoke(tmp_path):
    run = tmp_path / "run"
    assert main(["train", *TINY, "--out", str(run)]) == 0
    rows = read_progress(run)
    assert [r["phase"] for r in rows] == ["random", "random", "eval"]
    assert main(["evaluate", str(run), "--episodes", "1", "--no-progress"]) == 0
    assert (run / "evaluation.json").exists()
    other = tmp_path / "other"
    assert main(["train", *TINY, "--planner", "cem", "--elites", "4", "--out", str(other)]) == 0
    figure = tmp_path / "cmp.png"
    assert main(["compare", str(run), str(other), "--out", str(figure)]) == 0
    assert figure.stat().st_size > 1000


KILLABLE = ["--env", PM, "--preset", "fast", "--iterations", "2", "--random-episodes", "4",
            "--episodes-per-iteration", "2", "--eval-episodes", "2", "--max-episode-steps",
            "40", "--epochs", "3", "--hidden-sizes", "32,32", "--samples", "100",
            "--horizon", "5", "--threads", "1", "--no-progress", "--quiet", "--seed", "7"]


def _core(rows):
    keys = ("iteration", "episode", "env_steps", "ep_return", "ep_cost", "goals", "phase")
    return [tuple(None if isinstance(r[k], float) and np.isnan(r[k]) else r[k] for k in keys)
            for r in rows]


def test_a_killed_run_resumes_from_its_folder_with_nothing_lost_or_duplicated(tmp_path):
    reference = tmp_path / "reference"
    assert _cli("train", *KILLABLE, "--out", str(reference)).returncode == 0
    expected = _core(read_progress(reference))
    assert len(expected) == 4 + 2 + 2 + 2

    run = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "course_lib", "train", *KILLABLE,
                             "--out", str(run)], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 180
    progress = run / "progress.csv"
    while time.time() < deadline and proc.poll() is None:
        if progress.exists() and len(progress.read_text().splitlines()) - 1 >= 5:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = _core(read_progress(run))
    assert 5 <= len(partial) < len(expected) and not (run / "summary.json").exists()
    assert partial == expected[: len(partial)]

    resumed = _cli("train", "--out", str(run), "--resume", "--no-progress", "--quiet")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    final = _core(read_progress(run))
    assert final == expected                      # nothing lost, nothing twice
    assert len({(r[0], r[1]) for r in final}) == len(final)
    assert not list(run.rglob(".*.tmp"))


def test_train_config_runs_a_saved_run_again(tmp_path, capsys):
    """`train --config RUN/config.json` starts from a saved config, not a preset: the
    same seed then gives the same episodes (how the study's committed runs are rerun)."""
    src = tmp_path / "src"
    assert main(["train", *TINY, "--out", str(src)]) == 0
    again = tmp_path / "again"
    assert main(["train", "--config", str(src / "config.json"), "--out", str(again),
                 "--no-progress", "--quiet"]) == 0
    cut = lambda rows: [(r["phase"], r["ep_return"], r["ep_cost"]) for r in rows]  # noqa: E731
    saved = json.loads((src / "config.json").read_text())
    rerun = json.loads((again / "config.json").read_text())
    assert {k: v for k, v in rerun.items() if k not in ("progress", "verbose")} == \
        {k: v for k, v in saved.items() if k not in ("progress", "verbose")}
    # ... and so does the flat form of the run folders made before the settings were grouped
    flat = {k: v for k, v in saved.items() if k not in ("loop", "plan", "model", "kind")}
    for group in ("loop", "plan", "model"):
        flat.update(saved[group])
    (tmp_path / "flat.json").write_text(json.dumps(flat))
    assert main(["train", "--config", str(tmp_path / "flat.json"), "--out",
                 str(tmp_path / "flat"), "--no-progress", "--quiet"]) == 0
    assert cut(read_progress(tmp_path / "flat")) == cut(read_progress(src))
    assert cut(read_progress(again)) == cut(read_progress(src))
    # a folder works as well, and an option overrides the saved value
    assert main(["train", "--config", str(src), "--out", str(tmp_path / "h"), "--horizon",
                 "3", "--iterations", "1", "--quiet", "--no-progress"]) == 0
    assert json.loads((tmp_path / "h" / "config.json").read_text())["plan"]["horizon"] == 3
    capsys.readouterr()
    assert main(["train", "--config", str(src), "--preset", "fast", "--out",
                 str(tmp_path / "x")]) == 2
    assert "--config" in capsys.readouterr().err
    assert main(["train", "--config", str(tmp_path / "none"), "--out",
                 str(tmp_path / "y")]) == 2
    assert "config.json" in capsys.readouterr().err
