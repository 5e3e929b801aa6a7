"""Start JupyterLab on the notebooks, the way ``./course.sh lab`` does.

    python course_lib/lessons/lab.py [jupyter lab options]      # e.g. --port 8899

Run as a file it imports nothing of the course (only the standard library), so JupyterLab
starts even when the course's own packages are broken, and the setup notebook can say what
is wrong. Two things are set up before JupyterLab starts:

* As root (a container, a cloud VM) JupyterLab refuses to start without ``--allow-root``;
  it is added, with a one-line notice.
* The widget state is saved with the notebook (JupyterLab's setting "Save Widget State
  Automatically", turned on by a settings file of this package in the environment's
  ``share/jupyter/lab/settings/overrides.d``; a user's own setting still wins). A notebook
  reopened later then shows its sliders and figures as they were, instead of one "model
  not found" error per widget.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"
WIDGET_SETTINGS = {"@jupyter-widgets/jupyterlab-manager:plugin": {"saveState": True}}


def settings_file(prefix: str | None = None) -> Path:
    """Where JupyterLab reads this package's settings overrides (in the environment)."""
    return (Path(prefix or sys.prefix) / "share" / "jupyter" / "lab" / "settings"
            / "overrides.d" / "course_lib.json")


def install_settings(prefix: str | None = None) -> Path:
    """Write the settings overrides (only when missing or different); returns the file."""
    path = settings_file(prefix)
    text = json.dumps(WIDGET_SETTINGS, indent=2) + "\n"
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return path


def lab_command(args=(), notebook_dir=NOTEBOOKS, root: bool | None = None) -> list[str]:
    """The ``jupyter lab`` command line: the notebooks folder, then ``args``, and
    ``--allow-root`` when running as root (``root=None``: ask the OS)."""
    args = list(args)
    root = (hasattr(os, "geteuid") and os.geteuid() == 0) if root is None else root
    if root and "--allow-root" not in args:
        args.append("--allow-root")
    return [sys.executable, "-m", "jupyterlab", str(notebook_dir), *args]


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = lab_command(argv)
    if "--allow-root" in command and "--allow-root" not in argv:
        print("course_lib: running as root (a container or cloud VM?): starting JupyterLab "
              "with --allow-root", file=sys.stderr)
    install_settings()
    os.execv(command[0], command)


if __name__ == "__main__":
    main()
