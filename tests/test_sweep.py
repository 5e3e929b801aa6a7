"""`python -m course_lib sweep`: a sweep file's trials as run folders on a real local Ray
(2 CPUs, no dashboard), resumable after the driver is killed, and bad sweep files refused
in one line before anything is written."""

from __future__ import annotations

import contextlib
import csv
import importlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from course_lib.cli import main
from course_lib.mpc.runfolder import read_progress
from course_lib.sweep import load, parse

ROOT = Path(__file__).resolve().parents[1]
CI = ROOT / "sweeps" / "ci.toml"
NAMES = ["horizon-3_s0", "horizon-3_s1", "horizon-6_s0", "horizon-6_s1"]
# columns that measure time, not what the run did
TIMED = ("wall_s", "plan_ms")


def _sweep(out: Path, **popen) -> subprocess.Popen:
    command = [sys.executable, "-m", "course_lib", "sweep", str(CI), "--out", str(out),
               "--cpus", "2", "--no-progress"]
    env = {**os.environ, "RAY_ADDRESS": ""}  # a local Ray of its own, never a cluster
    return subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            **popen)


def _rows(folder: Path) -> list[dict]:
    """A run's progress rows less the timings, as text (so NaN equals NaN)."""
    return [{k: repr(v) for k, v in r.items() if k not in TIMED}
            for r in read_progress(folder / "progress.csv")]


def _summary(out: Path) -> list[dict]:
    with open(out / "summary.csv") as f:
        return [{k: v for k, v in r.items() if not k.startswith("wall_s")}
                for r in csv.DictReader(f)]


def _end_group(proc: subprocess.Popen) -> None:
    """Ray's agents outlive a killed driver: end the group this test started."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The ci sweep run once, uninterrupted."""
    out = tmp_path_factory.mktemp("sweep") / "ci"
    proc = _sweep(out)
    try:
        text, _ = proc.communicate(timeout=400)
    finally:
        _end_group(proc)
    assert proc.returncode == 0, text[-3000:]
    return out, text


def test_the_ci_sweep_writes_four_run_folders_and_a_summary(whole):
    out, text = whole
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == NAMES
    for name in NAMES:  # ordinary run folders, as `train` makes them
        for part in ("config.json", "progress.csv", "summary.json", "checkpoints/iter_002.pt"):
            assert (out / name / part).exists(), f"{name}/{part}"
    from course_lib.mpc.runfolder import RunFolder

    config = RunFolder.open(out / "horizon-6_s1").config()
    assert (config.plan.horizon, config.seed, config.threads) == (6, 1, 1)
    assert config.env_id == "course_lib/PointMass-v0" and config.loop.max_episode_steps == 60
    rows = _summary(out)
    assert [(r["setting"], r["horizon"], r["seeds"]) for r in rows] == [
        ("horizon-3", "3", "2"), ("horizon-6", "6", "2")]
    for r in rows:
        assert float(r["return_se"]) >= 0 and float(r["env_steps_mean"]) > 0
    assert "| horizon-3 | 3 | 2/2 |" in text and (out / "summary.png").stat().st_size > 5000
    # the summary on demand is the same table, from the folders alone
    md = (out / "summary.md").read_text()
    (out / "summary.md").unlink()
    assert main(["sweep", "--summary", "--out", str(out)]) == 0
    assert (out / "summary.md").read_text() == md


def test_a_sweep_killed_midway_resumes_to_the_same_rows(whole, tmp_path):
    out = tmp_path / "ci"
    proc = _sweep(out)
    try:
        state = ([], [])
        deadline = time.monotonic() + 300
        while proc.poll() is None and time.monotonic() < deadline:
            done = [n for n in NAMES if (out / n / "summary.json").exists()]
            started = [n for n in NAMES if (out / n / "progress.csv").exists()
                       and n not in done]
            state = (done, started)
            if done and started:
                # the driver, and the workers in the middle of their trials (left alone,
                # a worker finishes its trial before it notices the driver is gone)
                workers = [int(p.read_text() or 0) for p in out.glob("*/.lock")]
                proc.send_signal(signal.SIGKILL)
                for pid in workers:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(pid, signal.SIGKILL)
                _end_group(proc)
                proc.wait()
                break
            time.sleep(0.05)
        _wait_for_locks(out)
        done = [n for n in NAMES if (out / n / "summary.json").exists()]
        started = [n for n in NAMES if (out / n / "progress.csv").exists() and n not in done]
        assert done and started, f"never caught mid-way: {state}, {proc.communicate()[0][-2000:]}"
        kept = {n: (out / n / "summary.json").stat().st_mtime_ns for n in done}
        partial = {n: (out / n / "progress.csv").read_text().splitlines() for n in started}
    finally:
        _end_group(proc)
    assert not (out / "summary.csv").exists()

    again = _sweep(out)
    try:
        text, _ = again.communicate(timeout=400)
    finally:
        _end_group(again)
    assert again.returncode == 0, text[-3000:]
    for name in done:  # finished trials are kept as they were
        assert (out / name / "summary.json").stat().st_mtime_ns == kept[name]
    for name in started:  # unfinished ones went on from their folders: the rows they had,
        # timings and all, are kept, and the run was finished (summary.json)
        lines = (out / name / "progress.csv").read_text().splitlines()
        assert lines[:len(partial[name])] == partial[name]
        assert (out / name / "summary.json").exists()
    for name in NAMES:
        assert _rows(out / name) == _rows(whole[0] / name), name
    assert _summary(out) == _summary(whole[0])


def _wait_for_locks(out: Path, timeout: float = 60) -> None:
    """Until no worker of the killed sweep holds a run folder."""
    from course_lib.mpc.runfolder import _alive

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        pids = [int(p.read_text() or 0) for p in out.glob("*/.lock")]
        if not any(pid and _alive(pid) for pid in pids):
            return
        time.sleep(0.2)
    raise AssertionError("the killed sweep's workers still hold their run folders")


BASE = {"preset": "fast", "mode": "ci", "env": "course_lib/PointMass-v0", "seeds": [0, 1],
        "grid": {"horizon": [3, 6]}}


@pytest.mark.parametrize("change, message", [
    ({"grid": {"horizn": [3, 6]}}, "grid.horizn: not a setting of the config class; did you "
                                   "mean 'horizon'?"),
    ({"grid": {"horizon": [3, 0]}}, "grid (horizon=0): horizon: got 0, expected an integer >= 1"),
    ({"preset": None}, "preset: got nothing, expected a preset name"),
    ({"preset": "fastest"}, "preset: got 'fastest', expected one of"),
    ({"seed": 3}, "sweep file: unknown key 'seed' (did you mean 'seeds'?)"),
    ({"seeds": [0, -1]}, "seeds: got -1, expected an integer >= 0"),
    ({"grid": {"horizon": 3}}, "grid.horizon: got 3, expected a non-empty list of values"),
    ({"resources": {"cpu": 1}}, "resources: unknown key 'cpu' (did you mean 'cpus'?)"),
    ({"config": "course_lib.mpc:NoSuchConfig"}, "config: got 'course_lib.mpc:NoSuchConfig'"),
    ({"grid": {}, "trial": [{"name": "a", "horizon": 3}]},
     "trial.name: 'a' names two trials"),
    ({"grid": {}, "trial": [{"name": "a{seed}", "planer": "cem"}]},
     "trial 1: unknown key 'planer' (did you mean 'planner'?)"),
])
def test_a_bad_sweep_file_is_refused_in_one_line_before_anything(tmp_path, capsys, change,
                                                                   message):
    data = {k: v for k, v in {**BASE, **change}.items() if v is not None}
    spec = tmp_path / "bad.toml"
    spec.write_text(_toml(data))
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not out.exists()  # nothing written, and no Ray started


def test_a_folder_of_other_settings_is_refused(whole, tmp_path):
    data = {**BASE, "settings": {"samples": 20}}
    with pytest.raises(ValueError, match="horizon-3_s0: .* holds a run of other settings "
                                         r"\(samples, threads\)"):
        parse(data, whole[0])


def test_every_sweep_file_of_the_repository_reads(tmp_path):
    """The committed sweeps name real settings, presets, modules and trials."""
    files = sorted((ROOT / "sweeps").glob("*.toml"))
    assert {"ci.toml", "results.toml", "study.toml"} <= {f.name for f in files}
    for path in files:
        sweep = load(path, tmp_path / path.stem)
        assert sweep.trials, path.name
        for step in sweep.steps:
            assert set(step.needs) <= {t.name for t in sweep.trials}
            if step.module in ("course_lib", "course_lib_study"):  # a command that exists
                cli = importlib.import_module(f"{step.module}.cli")
                commands = next(a for a in cli.build_parser()._actions
                                if a.dest == "command").choices
                assert step.args[0] in commands, step.label
    study = load(ROOT / "sweeps" / "study.toml", tmp_path / "study")
    by_name = {t.name: t for t in study.trials}
    assert by_name["car_ens5_worst_s2"].fork == {
        "from": "car_ens5_s2", "at": 3, "refit": False,
        "settings": {"progress": False, "iterations": 4, "worst_case": True,
                     "cost_margin": 0.0}}
    assert by_name["point_near_hold4_s0"].config.loop.iterations == 4


def test_a_trial_holds_as_many_cpus_as_its_torch_threads(tmp_path):
    """The learned preset's Point runs on two threads: its trials hold two CPUs (one at a
    time on two cores), the Car's one, and none more than Ray has."""
    from course_lib.sweep.runner import trial_cpus

    sweep = load(ROOT / "sweeps" / "learned.toml", tmp_path / "learned")
    held = {t.name: trial_cpus(sweep, t, 2.0) for t in sweep.trials}
    assert held["learned_car_s1"] == 1.0 and held["learned_point_s1"] == 2.0, held
    assert trial_cpus(sweep, next(t for t in sweep.trials if "point" in t.name), 1.0) == 1.0


def _toml(data: dict) -> str:
    """A small TOML writer for the tests' specs (tables last)."""
    def value(v):
        if isinstance(v, str):
            return '"' + v + '"'
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + "}"
        return str(v)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if k != "trial"
             and not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict) and v:
            lines += [f"[{k}]", *(f"{a} = {value(b)}" for a, b in v.items())]
    for entry in data.get("trial", []):
        lines += ["[[trial]]", *(f"{a} = {value(b)}" for a, b in entry.items())]
    return "\n".join(lines) + "\n"
