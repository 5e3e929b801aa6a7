"""Run modes (COURSE_LIB_MODE): how large the budgets of a notebook or a test are.

* ``interactive`` (default): a student in JupyterLab; lesson sizes of about a minute a cell,
  live widgets.
* ``batch``: the same sizes, run head-less (papermill, nbconvert): every widget runs its
  function once with its defaults and nothing waits for a browser. (Headless notebook
  clients can hang on live widgets, a known nbclient limitation.)
* ``ci``: tiny budgets so every notebook runs in seconds under test; widgets stay live, so
  a browser test can move them (a head-less client only renders their first output).
* ``grade``: the graders' fixed sizes; never inherits a notebook's budget.
"""

from __future__ import annotations

import os

MODES = ("interactive", "batch", "ci", "grade")


def mode() -> str:
    """The current mode: ``interactive`` (default), ``ci`` (tiny budgets) or ``grade``."""
    value = os.environ.get("COURSE_LIB_MODE", "interactive").strip().lower() or "interactive"
    if value not in MODES:
        raise ValueError(f"COURSE_LIB_MODE: got {value!r}, expected one of {MODES}")
    return value


def is_ci() -> bool:
    return mode() == "ci"
