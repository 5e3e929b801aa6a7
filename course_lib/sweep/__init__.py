"""Sweeps: a grid (or list) of settings times seeds, each an ordinary run folder, on Ray.

::

    python -m course_lib sweep sweeps/ci.toml --out runs/ci       # a local Ray, a core each
    python -m course_lib sweep sweeps/ci.toml --out runs/ci --address HOST:6379   # a cluster
    python -m course_lib sweep --summary --out runs/ci            # the table and plot again

`spec` reads and checks a sweep file (every trial's config is built before anything
runs), `runner` runs the trials as Ray tasks, `summary` writes the table and the plot.
"""

from course_lib.sweep.spec import Sweep, Trial, load, parse
from course_lib.sweep.steps import Step

__all__ = ["Step", "Sweep", "Trial", "load", "parse"]
