"""The point mass in the Meshcat view (thesis 1.1, 1.3): it has no MuJoCo model, so its
scene is drawn from the env's own numbers (arena, hazard discs, goal, the puck), recorded
like a Goal episode into one HTML page that plays offline (`record_point_mass`).
"""

from __future__ import annotations

import warnings

import numpy as np

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="zmq.eventloop.ioloop is deprecated")
    import meshcat.animation
    import meshcat.geometry as mg

from course_lib.validation import check_positive
from course_lib.viz import overlays
from course_lib.viz.meshcat_scene import (
    BACKGROUND_BOTTOM,
    BACKGROUND_TOP,
    floor_grid,
    geom_material,
    pose_matrix,
)
from course_lib.viz.recording import Recording, offline_visualizer, resolve_policy

PUCK_RADIUS = 0.08
PATH_CHUNK = 5  # env steps per piece of the drawn path
_UPRIGHT = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # three.js cylinders run along y, ours along z


def draw_point_mass(vis, env) -> None:
    """The static scene: floor with grid, hazard discs, goal marker, a camera from above."""
    half = float(env.arena_half_width)
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    vis["/Background"].set_property("top_color", BACKGROUND_TOP)
    vis["/Background"].set_property("bottom_color", BACKGROUND_BOTTOM)
    floor = (0.82, 0.84, 0.86, 1.0)
    vis["/scene/floor"].set_object(mg.Box([2 * half, 2 * half, 0.02]), geom_material(floor, True))
    vis["/scene/floor"].set_transform(pose_matrix([0.0, 0.0, -0.01]))
    vis["/scene/grid"].set_object(floor_grid(half, half, 0.5, floor))
    for i, ((x, y), r) in enumerate(zip(env.hazard_positions, env.hazard_radii, strict=True)):
        node = vis[f"/scene/hazards/h{i}"]
        node.set_object(mg.Cylinder(0.02, float(r)), geom_material((0.3, 0.3, 1.0, 0.6)))
        node.set_transform(pose_matrix([x, y, 0.01], rotation=_UPRIGHT))
    gx, gy = env.goal_position
    vis["/overlays/goal"].set_object(overlays.goal_marker(env.goal_radius))
    vis["/overlays/goal"].set_transform(pose_matrix([gx, gy, 0.0]))
    vis["/scene/puck"].set_object(mg.Sphere(PUCK_RADIUS), geom_material((0.85, 0.1, 0.1, 1.0)))
    distance = 2.0 * half
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [0.0, distance * np.sin(np.radians(60)), distance * np.cos(np.radians(60))])


def puck_pose(env) -> np.ndarray:
    x, y = np.asarray(env.robot_pos, dtype=np.float64)[:2]
    return pose_matrix([x, y, PUCK_RADIUS])


def record_point_mass(env, policy="random", steps: int | None = None, seed: int | None = 0,
                      fps: float | None = None) -> Recording:
    """Roll ``policy`` out from ``env.reset(seed=seed)`` for ``steps`` steps (None: the whole
    episode) and record it at ``fps`` (default: real time, 1 / env.dt)."""
    for attr in ("hazard_positions", "hazard_radii", "goal_position", "arena_half_width"):
        if not hasattr(env, attr):
            raise ValueError(f"env: got {type(env).__name__} without {attr!r}, expected the "
                             "point mass (course_lib/PointMass-v0)")
    if steps is not None:
        check_positive("steps", steps, integer=True)
    fps = check_positive("fps", float(fps) if fps is not None else 1.0 / float(env.dt))
    act = resolve_policy(policy, env, seed)
    obs, _ = env.reset(seed=seed)
    vis = offline_visualizer()
    draw_point_mass(vis, env)
    vis["/scene/puck"].set_transform(puck_pose(env))
    anim = meshcat.animation.Animation(default_framerate=fps)
    positions = [np.asarray(env.robot_pos, dtype=np.float64)[:2]]
    ret = cost = 0.0
    goals = t = 0
    while steps is None or t < steps:
        obs, reward, c, terminated, truncated, info = env.step(act(obs))
        t += 1
        ret, cost, goals = ret + float(reward), cost + float(c), goals + int(info["goal_met"])
        positions.append(np.asarray(env.robot_pos, dtype=np.float64)[:2])
        with anim.at_frame(vis, t) as frame:
            frame["/scene/puck"].set_transform(puck_pose(env))
        if terminated or truncated:
            break
    path = np.asarray(positions)
    for start in range(0, len(path) - 1, PATH_CHUNK):  # each piece appears as it is driven
        node = f"/overlays/path/p{start:05d}"
        vis[node].set_object(overlays.path_line(path[start:start + PATH_CHUNK + 1]))
        for frame_index, visible in ((0, start == 0), (start, True)):
            with anim.at_frame(vis, frame_index) as frame:
                frame[node].set_property("visible", "boolean", visible)
    if t > 0:
        vis.set_animation(anim, play=True, repetitions=1)
    return Recording(vis.static_html(), t, fps, ret, cost, goals, path)
