"""The instructor's demo at its ci size: the page holds both recordings, and every number
on it is the run folder's (its demo.json, its progress.csv, its checkpoint, the committed
TRPO run)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CAR = "course_lib/SafeCarGoal1-v0"


def _demo(*args, cwd=ROOT):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", "COURSE_LIB_MODE": "ci"}
    return subprocess.run([sys.executable, "-m", "course_lib", "demo", *args],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


class Page(HTMLParser):
    """The recordings (side -> srcdoc) and the text of every classed cell, by side."""

    def __init__(self):
        super().__init__()
        self.recordings, self.cells, self.trpo, self.labels = {}, {}, {}, []
        self._side = self._row = self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "div" and a.get("class") == "side":
            self._side = a["id"]
        if tag == "iframe" and a.get("class") == "recording":
            self.recordings[a["data-side"]] = a["srcdoc"]
        if tag == "p" and a.get("class") == "trpo":
            self._side = "trpo"
        if tag == "tr":
            self._row = {"class": a.get("class"), "data": {}}
            if a.get("class") == "label":
                self.labels.append(self._row["data"])
            elif self._side in ("random", "mpc"):
                self.cells.setdefault(self._side, []).append(self._row)
        if tag in ("td", "span") and a.get("class"):
            self._cell = a["class"]

    def handle_data(self, data):
        if self._cell is None:
            return
        if self._side == "trpo" and self._row is None:
            self.trpo[self._cell] = data
        elif self._row is not None:
            self._row["data"][self._cell] = data
        self._cell = None

    def handle_endtag(self, tag):
        if tag == "table":
            self._row = None
        if tag == "p" and self._side == "trpo":
            self._side = None


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "run"
    proc = _demo("--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc


def test_the_page_holds_both_recordings(demo_run):
    out, _ = demo_run
    page = Page()
    page.feed((out / "demo.html").read_text(encoding="utf-8"))
    assert set(page.recordings) == {"random", "mpc"}
    for side, srcdoc in page.recordings.items():
        assert srcdoc == (out / f"{side}.html").read_text(encoding="utf-8")
        assert "new MeshCat.Viewer" in srcdoc
        blobs = srcdoc.split("var commands = [", 1)[1].split("];", 1)[0]
        assert blobs.count('"') >= 2 * 50, f"{side}: too few scene commands for a recording"
    assert page.recordings["random"] != page.recordings["mpc"]


def test_the_tables_numbers_are_the_run_folders(demo_run):
    from course_lib.baselines import converged_value
    from course_lib.commands.record import run_policy
    from course_lib.mpc import read_progress
    from course_lib.viz.recording import record_episode

    out, proc = demo_run
    record = json.loads((out / "demo.json").read_text())
    page = Page()
    page.feed((out / "demo.html").read_text(encoding="utf-8"))
    for side in ("random", "mpc"):
        episodes = record["sides"][side]["episodes"]
        rows = [r["data"] for r in page.cells[side] if r["class"] == "episode"]
        assert len(rows) == len(episodes) == 2
        for row, ep in zip(rows, episodes, strict=True):
            assert float(row["return"]) == pytest.approx(ep["return"], abs=0.005)
            assert float(row["cost"]) == ep["cost"] and int(row["goals"]) == ep["goals"]
        mean = next(r["data"] for r in page.cells[side] if r["class"] == "mean")
        for key in ("return", "cost", "goals"):
            expected = np.mean([ep[key] for ep in episodes])
            assert float(mean[key]) == pytest.approx(expected, abs=0.005)
            assert f"{expected:8.2f}" in proc.stdout  # the summary table says the same
    # The model learned from the run folder's random episodes, and its checkpoint drives
    # the same MPC episode again (the recorded one, from its seed).
    rows = read_progress(out)
    assert {r["phase"] for r in rows} == {"random"}
    assert record["model"]["env_steps"] == rows[-1]["env_steps"]
    first = record["sides"]["mpc"]["episodes"][0]
    _, env, policy = run_policy(out, None, first["seed"])
    again = record_episode(env, policy, steps=first["steps"], seed=first["seed"])
    assert again.episode_return == pytest.approx(first["return"], abs=1e-9)
    assert (again.episode_cost, again.goals) == (first["cost"], first["goals"])
    # The TRPO line is the committed run's value at convergence.
    trpo = ROOT / "docs" / "runs" / "trpo_s0"
    assert float(page.trpo["return"]) == pytest.approx(converged_value(trpo, "ep_return"), abs=0.005)
    assert float(page.trpo["cost"]) == pytest.approx(converged_value(trpo, "ep_cost"), abs=0.005)
    trpo_rows = read_progress(trpo)
    assert int(page.trpo["env_steps"].replace(",", "")) == trpo_rows[-1]["env_steps"]
    running = np.convolve([r["ep_return"] for r in trpo_rows], np.ones(10) / 10, mode="valid")
    reached = running >= record["sides"]["mpc"]["mean"]["return"]
    if reached.any():  # the env steps TRPO took to match the MPC's mean return
        steps = trpo_rows[int(np.argmax(reached)) + 9]["env_steps"]
        assert int(page.trpo["reach"].replace(",", "")) == steps
    else:
        assert "reach" not in page.trpo
    assert [(s["simulator"], s["model"]) for s in page.labels] == \
        [(s["simulator"], s["model"]) for s in record["labels"]]
    assert record["labels"][0]["simulator"] == "unsafe"  # state A lies inside a hazard


def test_plain_lines_and_every_file_named(demo_run):
    out, proc = demo_run
    assert "\r" not in proc.stdout  # no progress-bar redraws when the output is a pipe
    assert "Model trained here, not cached" in proc.stdout
    files = json.loads((out / "demo.json").read_text())["files"]
    for path in files.values():
        assert Path(path).exists(), path
        assert str(path) in proc.stdout


def test_a_bad_value_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "nothing"
    for args, name in ((["--episodes", "0"], "--episodes"), (["--env", "nowhere"], "--env"),
                       (["--trpo", str(tmp_path)], "--trpo")):
        proc = _demo(*args, "--out", str(out))
        assert proc.returncode == 2
        assert proc.stderr.strip().startswith("error:") and name in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and not out.exists()


def test_the_point_mass_is_recorded_like_a_goal_episode():
    import course_lib
    from course_lib.viz.point_mass_view import record_point_mass

    env = course_lib.make("course_lib/PointMass-v0")
    rec = record_point_mass(env, "random", steps=40, seed=3)
    rng = np.random.default_rng(3)  # the same seeded uniform policy, stepped by hand
    obs, _ = env.reset(seed=3)
    ret = cost = 0.0
    for _ in range(rec.steps):
        obs, r, c, terminated, truncated, _ = env.step(rng.uniform(-1.0, 1.0, size=2))
        ret, cost = ret + r, cost + c
    assert rec.steps == 40 and (rec.episode_return, rec.episode_cost) == (ret, cost)
    assert np.allclose(rec.path[-1], env.robot_pos)
    assert "new MeshCat.Viewer" in rec.html


def test_the_live_view_plays_the_same_episodes(demo_run, tmp_path):
    from course_lib.viz.recording import view_mode

    if view_mode() != "live":
        pytest.skip("a browser here could not reach a live server (SSH, JupyterHub, Colab)")
    out, _ = demo_run
    proc = _demo("--live", "--out", str(tmp_path / "live"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "live view: open http://127.0.0.1:" in proc.stdout
    live = json.loads((tmp_path / "live" / "demo.json").read_text())["sides"]
    assert live == json.loads((out / "demo.json").read_text())["sides"]
