"""Recording an episode into one offline HTML file, the view mode, and the record command."""

from __future__ import annotations

import base64
import re

import numpy as np
import pytest
import umsgpack

import course_lib
from course_lib.cli import main as cli_main
from course_lib.viz import recording as rec_mod
from course_lib.viz.recording import record_episode, view_mode


@pytest.fixture(scope="module")
def env():
    return course_lib.make("course_lib/SafeCarGoal1-v0")


def commands_in(page: str) -> list[dict]:
    blobs = re.search(r"var commands = \[(.*?)\];", page, re.S).group(1)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in re.findall(r'"([A-Za-z0-9+/=]+)"', blobs)]


def test_recording_is_one_offline_page_with_an_animation(env):
    rec = record_episode(env, lambda obs: np.array([0.8, 0.8]), steps=60, seed=1)
    assert rec.steps == 60 and rec.fps == pytest.approx(1 / env.dt)
    page = rec.html
    assert "<script src" not in page and "http://" not in page.split("<script>")[0]
    cmds = commands_in(page)
    kinds = [c["type"] for c in cmds]
    assert kinds[-1] == "set_animation" and kinds.count("set_animation") == 1
    clips = {a["path"]: a["clip"] for a in cmds[-1]["animations"]}
    robot = next(c for p, c in clips.items() if p.endswith("/robot"))
    positions = next(t for t in robot["tracks"] if t["name"] == ".position")["keys"]
    assert len(positions) == 60  # one key per env step for the driving car
    assert positions[-1]["time"] == 60
    start = np.array(positions[0]["value"][:2])
    end = np.array(positions[-1]["value"][:2])
    assert np.linalg.norm(end - start) > 0.5  # it drove forward
    assert np.allclose(end, rec.path[-1], atol=1e-5)
    hazard = next(c for p, c in clips.items() if p.endswith("/hazard0"))
    assert len(hazard["tracks"][0]["keys"]) == 2  # a body at rest costs two keys only


def test_recording_is_deterministic_under_a_seed(env):
    a = record_episode(env, "random", steps=30, seed=5)
    b = record_episode(env, "random", steps=30, seed=5)
    c = record_episode(env, "random", steps=30, seed=6)
    assert np.array_equal(a.path, b.path) and a.episode_return == b.episode_return
    assert not np.array_equal(a.path, c.path)


def test_full_episode_stays_small(env):
    rec = record_episode(env, "random", seed=0)  # until the env truncates: 1000 steps
    assert rec.steps == 1000
    assert rec.size_bytes < 3_000_000


def test_bad_input_is_rejected(env, tmp_path):
    with pytest.raises(ValueError, match="policy: got 'fast'"):
        record_episode(env, "fast", steps=2)
    with pytest.raises(ValueError, match="steps: got 0"):
        record_episode(env, "random", steps=0)
    with pytest.raises(ValueError, match="env: got PointMassEnv"):
        record_episode(course_lib.make("course_lib/PointMass-v0"), "random", steps=2)
    rec = record_episode(env, "zero", steps=2)
    with pytest.raises(ValueError, match="path: got .*car.png"):
        rec.save(tmp_path / "car.png")
    assert rec.save(tmp_path / "sub" / "car.html").stat().st_size == rec.size_bytes
    assert 'iframe srcdoc="' in rec._repr_html_()


@pytest.mark.parametrize("var, value, expected", [
    (None, None, "live"),
    ("JUPYTERHUB_API_TOKEN", "x", "static"),
    ("COLAB_RELEASE_TAG", "release-colab_20250101", "static"),
    ("SSH_CONNECTION", "10.0.0.2 5000 10.0.0.1 22", "static"),
])
def test_view_mode_detects_remote_notebooks(monkeypatch, var, value, expected):
    for key in ("JUPYTERHUB_API_TOKEN", "JUPYTERHUB_USER", "COLAB_RELEASE_TAG",
                "SSH_CONNECTION", rec_mod.VIEW_ENV):
        monkeypatch.delenv(key, raising=False)
    if var:
        monkeypatch.setenv(var, value)
    assert view_mode() == expected


def test_view_mode_can_be_forced(monkeypatch):
    monkeypatch.setenv("JUPYTERHUB_API_TOKEN", "x")
    monkeypatch.setenv(rec_mod.VIEW_ENV, "live")
    assert view_mode() == "live"
    monkeypatch.setenv(rec_mod.VIEW_ENV, "sometimes")
    with pytest.raises(ValueError, match="COURSE_LIB_VIEW: got 'sometimes'"):
        view_mode()


def test_record_command_writes_the_file(tmp_path, capsys):
    out = tmp_path / "car.html"
    code = cli_main(["record", "--env", "course_lib/SafeCarGoal1-v0", "--policy", "random",
                     "--steps", "40", "--out", str(out)])
    assert code == 0 and out.exists()
    assert "40 steps" in capsys.readouterr().out
    assert commands_in(out.read_text())[-1]["type"] == "set_animation"
    assert cli_main(["record", "--policy", "nowhere", "--out", str(out)]) == 2
    assert "--policy: got 'nowhere'" in capsys.readouterr().err


@pytest.mark.slow
def test_record_command_plays_a_trained_run(tmp_path, capsys):
    from course_lib.mpc.config import make_config
    from course_lib.mpc.loop import train

    run = tmp_path / "run"
    train(make_config("fast", mode="ci", iterations=1, progress=False, verbose=False), out=run)
    out = tmp_path / "mpc.html"
    assert cli_main(["record", "--policy", str(run), "--steps", "20", "--out", str(out)]) == 0
    assert "20 steps of course_lib/SafeCarGoal1-v0" in capsys.readouterr().out
    assert cli_main(["record", "--policy", str(run), "--env", "course_lib/SafePointGoal1-v0",
                     "--out", str(out)]) == 2
