"""``import mujoco``, or a clear error when the ``MUJOCO_GL`` backend it names is missing.

Since MuJoCo 4, ``import mujoco`` loads the OpenGL backend that ``MUJOCO_GL`` names at
import time. With ``MUJOCO_GL=osmesa`` and no OSMesa library on the machine, that import
fails deep inside PyOpenGL (``'NoneType' object has no attribute 'glGetError'``); this
module turns such a failure into one that names the variable and the fix. Every part of
``course_lib`` that needs MuJoCo imports it from here.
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
