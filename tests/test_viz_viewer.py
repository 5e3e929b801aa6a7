"""The live viewer: show, per-step update speed, overlays, ci mode, going on without 3D."""

from __future__ import annotations

import socket
import time
import webbrowser

import numpy as np
import pytest

import course_lib
from course_lib.viz import meshcat_server as srv
from course_lib.viz.meshcat_viewer import MeshcatViewer, open_viewer

pytestmark = pytest.mark.timeout(120)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def server():
    s = srv.MeshcatServer(web_port=free_port(), zmq_port=free_port())
    yield s
    s.close()


@pytest.fixture
def env():
    e = course_lib.make("course_lib/SafeCarGoal1-v0")
    e.reset(seed=2)
    return e


def test_viewer_follows_the_env_in_a_few_ms_per_step(server, env):
    with MeshcatViewer(env, server=server) as viewer:
        assert viewer.url == server.web_url
        window, sent = viewer.vis.window, []
        real_send = window.send
        window.send = lambda command: (sent.append(command.lower()), real_send(command))
        times = []
        for _ in range(50):
            env.step(np.array([0.7, 0.5]))
            start = time.perf_counter()
            viewer.update(env)
            times.append(time.perf_counter() - start)
        # What sets the cost: per frame, the car's 4 bodies and the newest path piece only
        # (not all 14 moving bodies: hazards and goal stand still). About 1 ms on an idle
        # 2-core machine (benchmarks/bench_meshcat.py); the bound leaves room for load.
        moved = [c["path"].rsplit("/", 1)[1] for c in sent if c["type"] == "set_transform"]
        assert {"robot", "left", "right", "rear"} <= set(moved)
        assert set(moved) <= {"robot", "left", "right", "rear", "vase0"}  # nothing at rest
        assert [c["type"] for c in sent].count("set_object") == 50  # one path piece a frame
        assert np.median(times) < 0.025
        assert len(viewer._path) == 51
        page = viewer.static_html()
        assert len(page) > 800_000  # the viewer's JS and the scene, from the server
    assert viewer.vis.window.zmq_socket.closed
    assert server.is_alive()  # the server outlives one viewer, for the next


def test_futures_overlay_takes_planar_positions(server, env):
    with MeshcatViewer(env, server=server) as viewer:
        viewer.show_futures(np.zeros((8, 5, 2)), costs=np.arange(8) % 2, chosen=0)
        with pytest.raises(ValueError, match=r"\[K, H, 2\]"):
            viewer.show_futures(np.zeros((8, 5)))
        viewer.clear_futures()
        viewer.clear_path()
        assert viewer._path == []
    with pytest.raises(ValueError, match="env: got PointMassEnv"):
        MeshcatViewer(course_lib.make("course_lib/PointMass-v0"), server=server)


def test_ci_mode_never_opens_a_browser(server, env, monkeypatch):
    opened = []
    monkeypatch.setattr(webbrowser, "open", lambda *a, **k: opened.append(a))
    monkeypatch.setenv("COURSE_LIB_MODE", "ci")
    MeshcatViewer(env, server=server, open_browser=True).close()
    assert opened == []


def test_no_server_means_no_3d_but_the_lesson_goes_on(env):
    with pytest.warns(RuntimeWarning, match="no 3D view"):
        viewer = open_viewer(env, server=None, host="192.0.2.1", port=free_port())
    assert viewer is None
    srv.close_shared_server()


def test_notebook_display_picks_live_or_static(server, env, monkeypatch):
    with MeshcatViewer(env, server=server) as viewer:
        monkeypatch.setenv("COURSE_LIB_VIEW", "live")
        assert f'src="{server.web_url}"' in viewer._repr_html_()
        monkeypatch.setenv("COURSE_LIB_VIEW", "static")
        assert "srcdoc=" in viewer._repr_html_()
