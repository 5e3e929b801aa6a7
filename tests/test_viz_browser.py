"""The 3D view in a real browser: Debian's Chromium, headless, software WebGL.

Each screenshot takes 1-4 s. The checks look for the scene's own colours (the red car,
the green goal), not for pixel variance, which the background gradient alone provides.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import psutil
import pytest
from PIL import Image

import course_lib
from course_lib.viz import meshcat_server as srv
from course_lib.viz.meshcat_viewer import MeshcatViewer
from course_lib.viz.recording import record_episode

CHROMIUM = shutil.which("chromium")
pytestmark = [
    pytest.mark.browser,
    pytest.mark.timeout(180),
    pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed "
                       "(apt-get install chromium; .ci/run installs it)"),
]


def screenshot(url: str, budget_ms: int, tmp_path: Path) -> np.ndarray:
    """An RGB screenshot [480, 640, 3] of ``url`` after ``budget_ms`` of virtual time."""
    png = tmp_path / f"shot_{budget_ms}_{abs(hash(url))}.png"  # hash: the #t= links differ
    with tempfile.TemporaryDirectory() as profile:  # a fresh profile every time
        subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
             "--disable-quic", "--no-first-run", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
             "--window-size=640,480", f"--virtual-time-budget={budget_ms}",
             f"--screenshot={png}", url],
            check=True, timeout=120, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return np.asarray(Image.open(png).convert("RGB")).astype(int)


def red_mask(img):  # the car's body, 0.85 0.15 0.15 under Phong shading
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > 120) & (g < 0.45 * r) & (b < 0.45 * r)


def green_mask(img):  # the translucent green goal over the grey floor
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (g > 120) & (g > r + 50) & (g > b + 50)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    rec = record_episode(env, lambda obs: np.array([0.6, 0.6]), steps=100, seed=4)
    return rec.save(tmp_path_factory.mktemp("rec") / "car.html")


def test_static_page_shows_the_red_car_and_the_green_goal(recorded, tmp_path):
    img = screenshot(recorded.resolve().as_uri(), 1000, tmp_path)
    assert red_mask(img).sum() > 100, "no red car in the picture"
    assert green_mask(img).sum() > 500, "no green goal in the picture"


def centre(mask) -> np.ndarray:
    return np.argwhere(mask).mean(axis=0)


def test_the_animation_plays_on_its_own(recorded, tmp_path):
    # 100 steps at 25 fps is a 4 s clip; at 2.5 s of virtual time the car has covered
    # more than half of its 1.8 m. A short budget keeps Chromium quick on a busy CPU.
    early = red_mask(screenshot(recorded.resolve().as_uri(), 300, tmp_path))
    late = red_mask(screenshot(recorded.resolve().as_uri(), 2500, tmp_path))
    assert early.sum() > 50 and late.sum() > 50
    assert np.linalg.norm(centre(late) - centre(early)) > 20  # pixels


def test_a_time_link_opens_the_clip_at_that_moment(recorded, tmp_path):
    uri = recorded.resolve().as_uri()
    start = red_mask(screenshot(uri + "#t=0", 600, tmp_path))
    end = red_mask(screenshot(uri + "#t=3.9", 600, tmp_path))
    again = red_mask(screenshot(uri + "#t=3.9", 1500, tmp_path))  # paused: it stays put
    assert start.sum() > 50 and end.sum() > 50
    assert np.linalg.norm(centre(end) - centre(start)) > 30  # pixels: it drove about 1.8 m
    assert np.linalg.norm(centre(again) - centre(end)) < 3


def test_live_url_renders_the_scene(tmp_path):
    ports = []
    for _ in range(2):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            ports.append(s.getsockname()[1])
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    env.reset(seed=4)
    with srv.MeshcatServer(web_port=ports[0], zmq_port=ports[1]) as server:
        with MeshcatViewer(env, server=server) as viewer:
            img = screenshot(viewer.url, 2000, tmp_path)
        pid = server.pid
    assert red_mask(img).sum() > 100 and green_mask(img).sum() > 500
    assert not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
