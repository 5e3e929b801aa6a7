"""The 3D view of the Goal task in Meshcat, live or recorded into one HTML file that plays
offline (thesis 3.1 scene, 3.3 the MPC loop at work): `MeshcatViewer` / `open_viewer` (a
live view with the path, the goal and the planner's futures as overlays), `record_episode`
(`Recording.save` writes the HTML), `MujocoScene` (the scene of any MuJoCo model),
`MeshcatServer` / `shared_server` (on 127.0.0.1 unless asked otherwise) and `view_mode`.
Submodules are imported on first use, so ``import course_lib.viz`` stays cheap.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "MujocoScene": "course_lib.viz.meshcat_scene",
    "MeshcatServer": "course_lib.viz.meshcat_server",
    "MeshcatServerError": "course_lib.viz.meshcat_server",
    "shared_server": "course_lib.viz.meshcat_server",
    "close_shared_server": "course_lib.viz.meshcat_server",
    "MeshcatViewer": "course_lib.viz.meshcat_viewer",
    "open_viewer": "course_lib.viz.meshcat_viewer",
    "Recording": "course_lib.viz.recording",
    "record_episode": "course_lib.viz.recording",
    "view_mode": "course_lib.viz.recording",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'course_lib.viz' has no attribute {name!r}")
