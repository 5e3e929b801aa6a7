"""``import mujoco`` (which loads the OpenGL backend ``MUJOCO_GL`` names), or an error that
names the variable and the fix when that backend is missing, instead of PyOpenGL's
``'NoneType' object has no attribute 'glGetError'``. All of ``course_lib`` imports it here.
"""

from __future__ import annotations

import os

try:
    import mujoco
except (AttributeError, ImportError, OSError) as err:  # a GL backend that is not installed
    backend = os.environ.get("MUJOCO_GL")
    if not backend:
        raise
    raise ImportError(
        f"import mujoco failed with MUJOCO_GL={backend!r}: the OpenGL backend it names is "
        "not installed (osmesa needs the Debian package libosmesa6, egl a GPU driver's "
        "libEGL). Unset MUJOCO_GL to simulate without rendering, or install the backend. "
        f"MuJoCo's import said: {type(err).__name__}: {err}") from err

__all__ = ["mujoco"]
