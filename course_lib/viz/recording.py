"""Record an episode as a Meshcat animation in one self-contained HTML file (thesis 3.1, 3.3)
that plays offline, with no server: `record_episode` draws into an `OfflineWindow` (an
in-memory scene) and `static_html` writes it with meshcat's bundled viewer (`Recording.link` saves it to a file
and shows it from there, so a notebook stays small). `view_mode`
says whether a notebook's browser can reach the live server instead.
"""

from __future__ import annotations

import base64
import html as html_lib
import os
import sys
import warnings
from pathlib import Path

import numpy as np

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated")
    import meshcat
    import meshcat.animation
    import umsgpack
    from meshcat.servers.tree import SceneTree, find_node, walk
    from meshcat.servers.zmqserver import VIEWER_ROOT

from course_lib.validation import check_choice, check_positive
from course_lib.viz import overlays
from course_lib.viz.meshcat_scene import MujocoScene, pose_matrix

VIEW_ENV = "COURSE_LIB_VIEW"
PATH_CHUNK = 25  # env steps per path piece: the path appears piece by piece as it is driven


def view_mode() -> str:
    """``"live"`` when the notebook's browser can reach a server on the kernel's machine,
    else ``"static"`` (the scene embedded in the output). $COURSE_LIB_VIEW = live | static
    decides when set; else static on JupyterHub, Colab and over SSH, where 127.0.0.1 is not
    the kernel's machine (a remote JupyterLab none of these reveal needs it set)."""
    forced = os.environ.get(VIEW_ENV, "").strip().lower()
    if forced:
        return check_choice(VIEW_ENV, forced, ("live", "static"))
    remote = ("JUPYTERHUB_API_TOKEN", "JUPYTERHUB_USER", "COLAB_RELEASE_TAG", "SSH_CONNECTION")
    remote = any(os.environ.get(key) for key in remote) or "google.colab" in sys.modules
    return "static" if remote else "live"


class OfflineWindow:
    """Meshcat's connection object without a server: it applies each command to an
    in-memory scene tree, the way the server does, and packs floats in single precision
    (the browser draws in float32 anyway), which keeps long recordings small."""

    web_url = None

    def __init__(self):
        self.tree = SceneTree()

    def send(self, command) -> None:
        data = command.lower()
        packed = umsgpack.packb(data, force_float_precision="single")
        kind = data["type"]
        if kind == "set_animation":
            self.tree.animation = packed  # the viewer resolves each clip's own path
            return
        path = [p for p in data["path"].split("/") if p]
        if kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        else:
            raise ValueError(f"command: got type {kind!r}, expected a scene command")

    def commands(self) -> list[bytes]:
        """Every packed command needed to rebuild the scene, parents before children and
        the animation last."""
        out, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations

    def get_scene(self) -> str:
        return static_html(self.commands())


def offline_visualizer() -> meshcat.Visualizer:
    """A `meshcat.Visualizer` that records into memory (see `OfflineWindow`)."""
    return meshcat.Visualizer(window=OfflineWindow())


def static_html(commands: list[bytes], title: str = "course_lib: Meshcat scene") -> str:
    """One HTML page holding meshcat's viewer and the given packed commands; it replays
    them synchronously and in order when the page loads, with no network access."""
    viewer_js = Path(VIEWER_ROOT, "main.min.js").read_text(encoding="utf-8")
    blobs = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{html_lib.escape(title)}</title>
<style>body {{margin: 0;}} #meshcat-pane {{width: 100vw; height: 100vh; overflow: hidden;}}</style>
</head><body><div id="meshcat-pane"></div>
<script>{viewer_js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var commands = [{blobs}];
for (var i = 0; i < commands.length; i++) {{
  var raw = atob(commands[i]);
  var bytes = new Uint8Array(raw.length);
  for (var j = 0; j < raw.length; j++) {{ bytes[j] = raw.charCodeAt(j); }}
  viewer.handle_command_bytearray(bytes);
}}
// "page.html#t=2.5" opens the animation paused at 2.5 s (a link to one moment)
var seek = /(?:^#|&)t=([0-9]*[.]?[0-9]+)/.exec(window.location.hash);
if (seek && viewer.animator && viewer.animator.actions.length) {{
  viewer.animator.pause();
  viewer.animator.seek(parseFloat(seek[1]));
}}
</script></body></html>
"""


def inline_html(page: str, height: int = 420) -> str:
    """A notebook output that shows ``page`` in an iframe (srcdoc): it needs no server,
    so it works where the live view cannot be reached."""
    check_positive("height", height, integer=True)
    return (f'<div style="height:{height}px;width:100%;resize:both;overflow:hidden">'
            f'<iframe srcdoc="{html_lib.escape(page, quote=True)}" '
            'style="width:100%;height:100%;border:none"></iframe></div>')


class Recording:
    """A recorded episode: the HTML page and what happened in it."""

    def __init__(self, page: str, steps: int, fps: float, episode_return: float,
                 episode_cost: float, goals: int, path: np.ndarray):
        self.html, self.steps, self.fps, self.goals, self.path = page, steps, fps, goals, path
        self.episode_return, self.episode_cost = episode_return, episode_cost

    @property
    def size_bytes(self) -> int:
        return len(self.html.encode("utf-8"))

    def save(self, path) -> Path:
        """Write the self-contained HTML file (parent folders are created). Opened as
        ``car.html#t=2.5`` it starts paused at 2.5 s of the clip, for a link to a moment."""
        out = Path(path)
        if out.suffix.lower() not in (".html", ".htm"):
            raise ValueError(f"path: got {str(path)!r}, expected a file name ending in .html")
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_text(self.html, encoding="utf-8")
        tmp.replace(out)  # a killed save leaves the old file or the new one, never half
        return out

    def display(self, height: int = 420):
        """The inline view for a notebook (an IPython HTML object): the whole page goes
        into the notebook (1-2 MB for 1000 steps); `link` keeps it in a file instead."""
        from IPython.display import HTML
        return HTML(inline_html(self.html, height))

    def link(self, path, height: int = 420):
        """Save the page to ``path`` and return a notebook output (IPython HTML) that
        shows it in an iframe loaded from that file, with a link to open it in a tab.
        The saved notebook then holds a few hundred bytes, not the scene. A relative
        ``path`` is taken from the notebook's folder, which is also where JupyterLab
        resolves the iframe's address (it serves the files under its root)."""
        from IPython.display import HTML

        check_positive("height", height, integer=True)
        out = self.save(path)
        src = html_lib.escape(out.resolve().as_uri() if out.is_absolute() else out.as_posix(),
                              quote=True)
        return HTML(f'<div style="height:{height}px;width:100%;resize:both;overflow:hidden">'
                    f'<iframe src="{src}" title="3D recording" '
                    'style="width:100%;height:100%;border:none"></iframe></div>'
                    f'<p>{html_lib.escape(repr(self))}: <a href="{src}" target="_blank">'
                    'open the recording in a new tab</a></p>')

    def _repr_html_(self) -> str:
        return inline_html(self.html)

    def __repr__(self) -> str:
        return (f"Recording({self.steps} steps at {self.fps:g} fps, return "
                f"{self.episode_return:.2f}, cost {self.episode_cost:g}, goals {self.goals}, "
                f"{self.size_bytes / 1e6:.2f} MB)")


def resolve_policy(policy, env, seed: int | None):
    """A callable obs -> action from "random" (uniform, seeded), "zero", or a callable."""
    low = np.asarray(env.action_space.low, dtype=np.float64)
    high = np.asarray(env.action_space.high, dtype=np.float64)
    if callable(policy):
        return policy
    if policy == "random":
        rng = np.random.default_rng(seed)
        return lambda obs: rng.uniform(low, high)
    if policy == "zero":
        return lambda obs: np.zeros_like(low)
    raise ValueError(f"policy: got {policy!r}, expected 'random', 'zero' or a callable "
                     "obs -> action")


def _compress(animation: meshcat.animation.Animation) -> None:
    """Drop keys equal to both neighbours: a body at rest (the vase, the goal between two
    visits) then costs two keys instead of one per step; playback is unchanged."""
    for clip in animation.clips.values():
        for track in clip.tracks.values():
            values = track.values
            keep = [i for i in range(len(values)) if i in (0, len(values) - 1)
                    or values[i] != values[i - 1] or values[i] != values[i + 1]]
            track.frames = [track.frames[i] for i in keep]
            track.values = [values[i] for i in keep]


def _goal_pose(env) -> np.ndarray:
    x, y = np.asarray(env.goal_position, dtype=np.float64)[:2]
    return pose_matrix([x, y, 0.0])


def record_episode(env, policy="random", steps: int | None = None, seed: int | None = 0,
                   fps: float | None = None, show_path: bool = True) -> Recording:
    """Roll ``policy`` out for ``steps`` env steps (None: the whole episode) from
    ``env.reset(seed=seed)``, recorded at ``fps`` (default: real time, 1 / env.dt)."""
    for attr in ("model", "data", "reset", "step", "action_space"):
        if not hasattr(env, attr):
            raise ValueError(f"env: got {type(env).__name__} without {attr!r}, expected a "
                             "MuJoCo env with model, data and the CMDP step")
    if steps is not None:
        check_positive("steps", steps, integer=True)
    act = resolve_policy(policy, env, seed)
    fps = float(fps) if fps is not None else 1.0 / float(getattr(env, "dt", 1 / 30))
    check_positive("fps", fps)
    obs, _ = env.reset(seed=seed)
    scene = MujocoScene(env.model)
    vis = offline_visualizer()
    scene.draw(vis, env.data)
    has_goal = hasattr(env, "goal_position")
    if has_goal:
        vis["/overlays/goal"].set_object(overlays.goal_marker(getattr(env, "goal_radius", 0.3)))
        vis["/overlays/goal"].set_transform(_goal_pose(env))
    anim = meshcat.animation.Animation(default_framerate=fps)
    track = hasattr(env, "robot_pos")
    positions = [np.asarray(env.robot_pos, dtype=np.float64)[:2]] if track else []
    ret = cost = 0.0
    goals = t = 0
    while steps is None or t < steps:
        obs, reward, c, terminated, truncated, info = env.step(act(obs))
        t += 1
        ret, cost = ret + float(reward), cost + float(c)
        goals += int(info.get("goal_met", 0))  # a count under action repeat
        with anim.at_frame(vis, t) as frame:
            for body in scene.moving_bodies:
                frame[scene.body_paths[body]].set_transform(scene.body_pose(env.data, body))
            if has_goal:
                frame["/overlays/goal"].set_transform(_goal_pose(env))
        if positions:
            positions.append(np.asarray(env.robot_pos, dtype=np.float64)[:2])
        if terminated or truncated:
            break
    path = np.asarray(positions).reshape(-1, 2)
    if show_path and len(path) > 1:
        _add_growing_path(vis, anim, path)
    _compress(anim)
    if t > 0:
        vis.set_animation(anim, play=True, repetitions=1)
    return Recording(vis.static_html(), t, fps, ret, cost, goals, path)


def _add_growing_path(vis, anim, path: np.ndarray) -> None:
    """The executed path in pieces of PATH_CHUNK steps, each shown from the frame the
    robot starts driving it (a "visible" track per piece)."""
    for start in range(0, len(path) - 1, PATH_CHUNK):
        node = f"/overlays/path/p{start:05d}"
        vis[node].set_object(overlays.path_line(path[start:start + PATH_CHUNK + 1]))
        with anim.at_frame(vis, 0) as frame:
            frame[node].set_property("visible", "boolean", start == 0)
        if start > 0:
            with anim.at_frame(vis, start) as frame:
                frame[node].set_property("visible", "boolean", True)
