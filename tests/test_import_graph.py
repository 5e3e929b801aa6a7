"""The shape of the core: it never imports the study, its layers only look down, and it
stays small enough to read (docs/design.md, "Layers")."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parents[1] / "course_lib"
STUDY = "course_lib_study"
MAX_MODULE_LINES = 400
# The thesis's layers are what a reader reads in an afternoon; the tools around them
# (the grader's sandbox, the command line, sweeps, widgets, the 3D view) have a budget
# of their own, so that hardening a tool never has to be paid for by cutting a lesson.
TOOLS = ("grading", "commands", "lessons", "viz", "sweep", "cli.py", "__main__.py")
MAX_THESIS_LINES, MAX_TOOL_LINES = 7100, 5500

# Each layer may not import these (they sit above it).
ABOVE = {
    "envs": ("models", "planners", "mpc", "safety", "baselines", "viz", "lessons", "grading"),
    "cmdp": ("envs", "models", "planners", "mpc", "safety", "viz", "lessons"),
    "models": ("planners", "mpc", "safety", "baselines", "viz", "lessons", "grading"),
    "planners": ("mpc", "safety", "baselines", "viz", "lessons", "grading"),
    "safety": ("mpc", "baselines", "viz", "lessons", "grading"),
    "mpc": ("baselines", "viz", "lessons", "grading"),
}


def _modules():
    return sorted(CORE.rglob("*.py"))


def _imports(path: Path) -> list[str]:
    """Every module name ``path`` imports, by statement or by a literal
    ``importlib.import_module("...")`` / ``__import__("...")``."""
    names = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if called in ("import_module", "__import__") and isinstance(node.args[0].value, str):
                names.append(node.args[0].value)
    return names


def test_no_core_module_imports_the_study():
    hits = [(str(p.relative_to(CORE.parent)), n) for p in _modules() for n in _imports(p)
            if n == STUDY or n.startswith(STUDY + ".")]
    assert not hits, hits


def test_the_core_runs_a_whole_loop_without_loading_the_study(tmp_path):
    code = f"""
import importlib, pkgutil, sys
import course_lib
for info in pkgutil.walk_packages(course_lib.__path__, "course_lib."):
    if not info.name.endswith("__main__"):
        importlib.import_module(info.name)
from course_lib.mpc import make_config, train
train(make_config("fast", mode="ci", env_id="course_lib/PointMass-v0", verbose=False,
                  iterations=1), out={str(tmp_path / "run")!r})
assert not [m for m in sys.modules if m.split(".")[0] == {STUDY!r}], "the study was loaded"
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]


@pytest.mark.parametrize("layer", sorted(ABOVE))
def test_layers_only_look_down(layer):
    above = tuple(f"course_lib.{name}" for name in ABOVE[layer])
    hits = [(str(p.relative_to(CORE)), n) for p in sorted((CORE / layer).rglob("*.py"))
            for n in _imports(p) if n.startswith(above)]
    assert not hits, hits


def test_the_core_stays_small_enough_to_read():
    lines = {p.relative_to(CORE): len(p.read_text().splitlines()) for p in _modules()}
    tools = sum(n for p, n in lines.items() if p.parts[0] in TOOLS)
    thesis = sum(lines.values()) - tools
    assert thesis <= MAX_THESIS_LINES, f"the thesis's layers have {thesis} lines"
    assert tools <= MAX_TOOL_LINES, f"the tools have {tools} lines"
    long = {str(k): v for k, v in lines.items() if v > MAX_MODULE_LINES}
    assert not long, long
