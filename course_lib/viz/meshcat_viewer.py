"""A live 3D view of an env for notebooks and scripts (thesis 3.1 scene, 3.3 MPC loop).

    with MeshcatViewer(env) as viewer:        # starts (or reuses) the kernel's server
        obs, info = env.reset(seed=0)
        viewer.show(env)                      # the whole scene, once
        for t in range(200):
            obs, r, c, term, trunc, info = env.step(policy(obs))
            viewer.update(env)                # ~1 ms: only the moving bodies are sent

Overlays: the executed path, the current goal and the planner's futures (`show_futures`).
In a notebook the viewer shows the live iframe, or the static scene where the browser
cannot reach the server (`course_lib.viz.recording.view_mode`); under COURSE_LIB_MODE=ci
no browser is opened. `open_viewer` returns None when no server can be started.
"""

from __future__ import annotations

import warnings
import webbrowser

import numpy as np

from course_lib.modes import is_ci
from course_lib.viz import overlays
from course_lib.viz.meshcat_scene import MujocoScene, pose_matrix
from course_lib.viz.meshcat_server import MeshcatServer, MeshcatServerError, shared_server
from course_lib.viz.recording import inline_html, view_mode

PATH_CHUNK = 100  # points per path piece: each update resends only the newest piece


class MeshcatViewer:
    """Shows an env with ``model`` / ``data`` in Meshcat and keeps it in step; ``server``
    defaults to the kernel's shared one (started on ``host`` / ``port``)."""

    def __init__(self, env=None, *, server: MeshcatServer | None = None, host: str | None = None,
                 port: int = 7000, open_browser: bool = False):
        self.server = server if server is not None else shared_server(host=host, web_port=port)
        self.vis = self.server.visualizer()
        self.scene: MujocoScene | None = None
        self._last: dict = {}
        self._path: list[np.ndarray] = []
        self._goal: np.ndarray | None = None
        self._closed = False
        if open_browser and not is_ci():
            webbrowser.open(self.url, new=2)
        if env is not None:
            self.show(env)

    @property
    def url(self) -> str:
        """The live view's address (on 127.0.0.1 unless the server was asked otherwise)."""
        return self.server.web_url

    def show(self, env) -> None:
        """Draw the env's whole scene from its current state (after ``env.reset``)."""
        if not (hasattr(env, "model") and hasattr(env, "data")):
            raise ValueError(f"env: got {type(env).__name__}, expected an env with MuJoCo "
                             "'model' and 'data' (the Goal task has them)")
        self.vis["/mujoco"].delete()
        self.vis["/overlays"].delete()
        self.scene = MujocoScene(env.model)
        self.scene.draw(self.vis, env.data)
        # draw() placed every body: remember those poses, so updates send only changes
        self._last = {b: self.scene.body_pose(env.data, b) for b in self.scene.moving_bodies}
        self._path, self._goal = [], None
        self._follow(env)

    def update(self, env) -> None:
        """Move the scene to the env's current state: moving bodies, path and goal."""
        if self.scene is None or self.scene.model is not env.model:
            self.show(env)
            return
        self._last = self.scene.update(self.vis, env.data, self._last)
        self._follow(env)

    def _follow(self, env) -> None:
        if hasattr(env, "robot_pos"):
            self._path.append(np.asarray(env.robot_pos, dtype=np.float64)[:2].copy())
            n = len(self._path)
            first = ((n - 2) // PATH_CHUNK) * PATH_CHUNK if n > 1 else 0
            piece = np.asarray(self._path[first:])
            self.vis[f"/overlays/path/p{first:06d}"].set_object(overlays.path_line(piece))
        if hasattr(env, "goal_position"):
            goal = np.asarray(env.goal_position, dtype=np.float64)[:2]
            if self._goal is None:
                radius = float(getattr(env, "goal_radius", 0.3))
                self.vis["/overlays/goal"].set_object(overlays.goal_marker(radius))
            if self._goal is None or not np.array_equal(goal, self._goal):
                self.vis["/overlays/goal"].set_transform(pose_matrix([goal[0], goal[1], 0.0]))
                self._goal = goal.copy()

    def show_futures(self, positions, start_xy=None, costs=None, chosen: int | None = None):
        """Draw the planner's K futures ``[K, H, 2]`` from ``start_xy`` (default: the last
        path point); see `overlays.futures_segments`."""
        if start_xy is None:
            if not self._path:
                raise ValueError("start_xy: got None before any update, expected the robot's "
                                 "planar position")
            start_xy = self._path[-1]
        self.vis["/overlays/futures"].set_object(
            overlays.futures_segments(start_xy, positions, costs, chosen))

    def clear_futures(self) -> None:
        self.vis["/overlays/futures"].delete()

    def clear_path(self) -> None:
        """Forget the path drawn so far (e.g. at a new episode)."""
        self.vis["/overlays/path"].delete()
        self._path = []

    def static_html(self) -> str:
        """The current scene as one self-contained HTML page (from the server)."""
        return self.vis.static_html()

    def _repr_html_(self) -> str:
        if view_mode() == "live":
            return (f'<div style="height:420px;width:100%;resize:both;overflow:hidden">'
                    f'<iframe src="{self.url}" style="width:100%;height:100%;border:none">'
                    f'</iframe></div><p>Live view: <a href="{self.url}">{self.url}</a></p>')
        return inline_html(self.static_html()) + (
            "<p>Static view: this browser cannot reach the kernel's live server "
            "(set COURSE_LIB_VIEW=live to change).</p>")

    def close(self) -> None:
        """Close this viewer's connection; the shared server stays for the next viewer
        (it is stopped at interpreter exit, or by `close_shared_server`)."""
        if not self._closed:
            self._closed = True
            self.vis.window.close()

    def __enter__(self) -> MeshcatViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_viewer(env=None, **kwargs) -> MeshcatViewer | None:
    """A `MeshcatViewer`, or None with a warning when the server cannot be started."""
    try:
        return MeshcatViewer(env, **kwargs)
    except MeshcatServerError as err:
        warnings.warn(f"no 3D view: {err}", RuntimeWarning, stacklevel=2)
        return None
