"""The notebooks: committed clean, built to the course's pattern, and run top to bottom.

Each notebook runs under papermill in its own process with ``COURSE_LIB_MODE=ci`` (tiny
budgets, widgets called once with their defaults, no live 3D server), with ``SEED`` injected
as a papermill parameter so the parameters cell is exercised too, and ``MPLBACKEND=Agg``.
Every notebook starts with ``%matplotlib inline``, which is just as headless but renders each
displayed figure to PNG, so a figure that cannot be drawn fails here (with Agg alone IPython
would show a figure as its text repr and never draw it).
Torch and BLAS get one thread each: on a shared 2-core machine two threads per process
fight each other and training becomes several times slower.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = (
    "00_setup_check.ipynb",
    "01_cmdp.ipynb",
    "02_mpc_random_shooting.ipynb",
    "03_cross_entropy_method.ipynb",
    "04_safe_exploration.ipynb",
    "05_model_based_vs_model_free.ipynb",
    "06_neural_network_dynamics.ipynb",
    "07_safety_gym_car.ipynb",
    "08_mpc_on_the_car.ipynb",
    "09_future_work.ipynb",
)
PER_NOTEBOOK_S = 120      # the target is well under a minute each; this is the hard stop
PER_CELL_S = 90


def _load(name: str) -> dict:
    return json.loads((NOTEBOOK_DIR / name).read_text(encoding="utf-8"))


def _source(cell: dict) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def test_the_notebook_set_is_complete():
    found = sorted(p.name for p in NOTEBOOK_DIR.glob("*.ipynb"))
    assert found == sorted(NOTEBOOKS), f"notebooks/ holds {found}"


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_committed_without_outputs(name):
    """Outputs, execution counts and widget state must never be committed (nbstripout)."""
    nb = _load(name)
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            assert cell.get("outputs") == [], f"{name} cell {i} has outputs"
            assert cell.get("execution_count") is None, f"{name} cell {i} has an execution count"
    assert "widgets" not in nb.get("metadata", {}), f"{name} keeps widget state in its metadata"


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_follows_the_lesson_pattern(name):
    """A title, what you will learn, the thesis sections, a tagged parameters cell holding
    only assignments, questions, and (for chapters with an exercise) the grader cell."""
    nb = _load(name)
    cells = nb["cells"]
    first = _source(cells[0])
    assert cells[0]["cell_type"] == "markdown" and first.startswith("# "), "no title"
    assert "What you will learn" in first and "Thesis sections" in first
    tagged = [c for c in cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(tagged) == 1, "expected exactly one cell tagged 'parameters'"
    lines = [ln for ln in _source(tagged[0]).splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines and all("=" in ln.split("#")[0] for ln in lines), "parameters: assignments only"
    comments = [ln.split("#", 1)[1] for ln in lines if "#" in ln]
    assert not any("=" in c for c in comments), "papermill cannot parse '=' in a comment there"
    assert any(ln.startswith("SEED =") for ln in lines), "every notebook takes a SEED"
    text = "\n".join(_source(c) for c in cells)
    assert "## Check your understanding" in text
    code = "\n".join(_source(c) for c in cells if c["cell_type"] == "code")
    assert "input(" not in code, "nothing may wait for input"
    assert "course_lib" in code
    if name[:2] in {"01", "02", "03", "04", "05", "06", "08"}:
        assert "grade_exercise(" in _source(cells[-1]), "the last cell grades the exercise"


def _run(name: str, out: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COURSE_LIB_MODE": "ci", "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "COURSE_LIB_VIEW": "static", "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "papermill", str(NOTEBOOK_DIR / name), str(out),
           "-p", "SEED", "1", "-k", "python3", "--cwd", str(NOTEBOOK_DIR),
           "--no-progress-bar", "--execution-timeout", str(PER_CELL_S), "--log-level", "WARNING"]
    return subprocess.run(cmd, env=env, capture_output=True, text=True,
                          timeout=PER_NOTEBOOK_S, cwd=ROOT)


@pytest.mark.slow
@pytest.mark.timeout(PER_NOTEBOOK_S + 30)
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_runs_top_to_bottom_in_ci_mode(name, tmp_path):
    start = time.perf_counter()
    proc = _run(name, tmp_path / name)
    elapsed = time.perf_counter() - start
    assert proc.returncode == 0, f"{name} failed after {elapsed:.0f} s:\n{proc.stderr[-6000:]}"
    executed = json.loads((tmp_path / name).read_text(encoding="utf-8"))
    errors = [o for c in executed["cells"] if c["cell_type"] == "code"
              for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, f"{name}: {errors[0].get('ename')}: {errors[0].get('evalue')}"
    images = sum("image/png" in o.get("data", {}) for c in executed["cells"]
                 if c["cell_type"] == "code" for o in c.get("outputs", []))
    assert images >= 1 or name.startswith("00"), f"{name} drew no figure"
    print(f"{name}: {elapsed:.1f} s, {images} figures")


# ----------------------------------------------------------------------------- widgets
def test_widgets_in_ci_mode_call_once_with_defaults_and_build_nothing():
    from course_lib.lessons.widgets import Choice, IntSlider, LogSlider, interactive_plot

    calls = []
    handle = interactive_plot(lambda h, k, rule, fixed: calls.append((h, k, rule, fixed)),
                              mode="ci", h=IntSlider(5, 1, 20), k=LogSlider(100, 10, 1000, integer=True),
                              rule=Choice("penalty", ["penalty", "lowest_cost"]), fixed=3)
    assert calls == [(5, 100, "penalty", 3)]
    assert handle.widget is None and handle.calls == 1


def test_widgets_in_interactive_mode_redraw_when_a_control_moves():
    from course_lib.lessons.widgets import FloatSlider, IntSlider, interactive_plot

    seen = []
    handle = interactive_plot(lambda a, b: seen.append((a, b)), mode="interactive",
                              a=IntSlider(2, 0, 9), b=FloatSlider(0.5, 0.0, 1.0, 0.1))
    assert seen == [(2, 0.5)]                      # drawn once at once, with the defaults
    slider = handle.widget.children[0].children[0]
    slider.value = 7
    assert seen[-1] == (7, 0.5) and handle.calls == 2


def test_widget_controls_reject_bad_ranges():
    from course_lib.lessons.widgets import Choice, IntSlider, LogSlider, interactive_plot

    with pytest.raises(ValueError, match="value"):
        IntSlider(30, 1, 20)
    with pytest.raises(ValueError, match="value"):
        LogSlider(1e-3, 0.0, 1.0)
    with pytest.raises(ValueError, match="value"):
        Choice("adam", ["sgd"])
    with pytest.raises(ValueError, match="fn"):
        interactive_plot(3, mode="ci")


def test_by_mode_prefers_an_explicit_value(monkeypatch):
    from course_lib import lessons

    monkeypatch.setenv("COURSE_LIB_MODE", "ci")
    assert lessons.by_mode(1, 100) == 1 and lessons.by_mode(1, 100, value=7) == 7
    monkeypatch.setenv("COURSE_LIB_MODE", "interactive")
    assert lessons.by_mode(1, 100) == 100
