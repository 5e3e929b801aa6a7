"""The pytest plugin behind exercises/ (loaded by ``exercises/conftest.py``): submission
loading, points, timeouts, results JSON. Each exercise folder holds ``student.py`` (what the
student edits), ``reference.py`` (the same functions written plainly in numpy / torch,
without the library; tests/test_exercise_references.py holds them against it) and
``test_*.py`` graders that use the ``submission`` fixture.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

import pytest

DEFAULT_TIMEOUT_S = 10.0
_RESULTS: dict[str, dict] = {}
_LOAD_ERRORS: dict[str, str] = {}
_FLAGS: dict[str, list[str]] = {}


def pytest_addoption(parser):
    group = parser.getgroup("grading")
    group.addoption("--submission", default=None,
                    help="file to grade instead of the folder's student.py, or 'reference' for "
                         "the folder's reference.py")
    group.addoption("--results-json", default=None,
                    help="where to write the Gradescope-style results (default: results.json "
                         "next to the graded exercise)")


def pytest_configure(config):
    # Grading never inherits a notebook's shortened budgets: the graders fix their own sizes.
    os.environ["COURSE_LIB_MODE"] = "grade"
    config.addinivalue_line("markers", "points(n): points this test is worth")
    # A student's infinite loop must fail that one test, not the whole run: use SIGALRM.
    if hasattr(config.option, "timeout_method"):
        config.option.timeout_method = "signal"


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(DEFAULT_TIMEOUT_S))


def _exercise_dir(request) -> Path:
    return Path(request.node.path).parent


def _forbidden_imports(path: Path) -> list[str]:
    """Imports of the library: a student file needs nothing from it, so any is a shortcut."""
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"))
    except SyntaxError:
        return []
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("course_lib"):
            found.extend(f"from {node.module} import {alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            found.extend(f"import {a.name}" for a in node.names if a.name.startswith("course_lib"))
        elif isinstance(node, ast.Call) and getattr(node.func, "id", "") == "__import__":
            found.append("__import__(...)")
    return found


def _load_module(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def submission(request):
    """The module under grade: student.py, a --submission file, or the reference."""
    folder = _exercise_dir(request)
    choice = request.config.getoption("--submission")
    tag = folder.name.replace("-", "_")
    if choice == "reference":
        path = folder / "reference.py"
    else:
        path = Path(choice).resolve() if choice else folder / "student.py"
    if not path.is_file():
        _LOAD_ERRORS[str(path)] = "file not found"
        pytest.fail(f"submission: no file at {path}", pytrace=False)
    try:
        module = _load_module(path, f"_submission_{tag}")
    except BaseException as err:  # SyntaxError, ImportError, anything raised at import
        msg = f"{type(err).__name__}: {err}"
        _LOAD_ERRORS[str(path)] = msg
        pytest.fail(f"could not import the submission {path.name}: {msg}. Fix the error and "
                    "grade again; every test scores 0 until it imports.", pytrace=False)
    if choice != "reference":
        reference = _load_module(folder / "reference.py", f"_reference_{tag}")
        names = set(getattr(reference, "__all__", []))
        flags = _forbidden_imports(path)
        for name in names:
            fn = getattr(module, name, None)
            if fn is not None and getattr(fn, "__module__", "").startswith("course_lib"):
                flags.append(f"{name} is the library's own function")
        if flags:
            _FLAGS[str(path)] = flags
            module.__grading_flags__ = flags
    return module


@pytest.fixture(scope="module")
def reference(request):
    """The folder's reference.py (a plain implementation, held against the library by
    tests/test_exercise_references.py), to compare against."""
    folder = _exercise_dir(request)
    return _load_module(folder / "reference.py", f"_reference_{folder.name.replace('-', '_')}")


@pytest.fixture(autouse=True)
def no_reference_shortcut(request):
    """A submission that uses the library instead of its own code scores 0 on every test."""
    if "submission" in request.fixturenames:
        module = request.getfixturevalue("submission")
        flags = getattr(module, "__grading_flags__", None)
        if flags:
            pytest.fail("flagged: the submission uses the library instead of its own code "
                        f"({'; '.join(flags)})", pytrace=False)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    marker = item.get_closest_marker("points")
    points = float(marker.args[0]) if marker and marker.args else 1.0
    entry = _RESULTS.setdefault(item.nodeid, {
        "name": item.nodeid.split("::", 1)[-1], "exercise": Path(item.path).parent.name,
        "max_score": points, "score": 0.0, "status": "passed", "output": ""})
    if report.when == "call" and report.passed:
        entry["score"] = points
    if report.failed:
        entry["score"] = 0.0
        entry["status"] = "failed"
        text = getattr(report, "longreprtext", "") or str(report.longrepr)
        if "Timeout" in text:
            text = f"timed out after {_timeout_of(item)} s (an endless loop?)\n" + text[-800:]
        entry["output"] = text[-2000:]
    if report.skipped:
        entry["status"] = "skipped"


def _timeout_of(item) -> float:
    marker = item.get_closest_marker("timeout")
    return float(marker.args[0]) if marker and marker.args else DEFAULT_TIMEOUT_S


def _results_path(config) -> Path:
    chosen = config.getoption("--results-json")
    if chosen:
        return Path(chosen)
    exercises = {e["exercise"] for e in _RESULTS.values()}
    base = Path(config.rootpath) / "exercises"
    if len(exercises) == 1:
        return base / exercises.pop() / "results.json"
    return base / "results.json"


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    if not _RESULTS:
        return
    tests = list(_RESULTS.values())
    score = sum(t["score"] for t in tests)
    max_score = sum(t["max_score"] for t in tests)
    result = {"score": score, "max_score": max_score, "execution_time": time.process_time(),
              "tests": [{k: t[k] for k in ("name", "score", "max_score", "status", "output")}
                        for t in tests]}
    if _LOAD_ERRORS or _FLAGS:
        result["output"] = "\n".join([f"import failed: {p}: {m}" for p, m in _LOAD_ERRORS.items()]
                                     + [f"flagged: {p}: {'; '.join(f)}" for p, f in _FLAGS.items()])
    path = _results_path(config)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2), encoding="utf-8")
    os.replace(tmp, path)
    tr = terminalreporter
    tr.section("points")
    width = max(len(t["name"]) for t in tests)
    for t in tests:
        tr.write_line(f"{t['name']:<{width}}  {t['score']:>5.1f} / {t['max_score']:<5.1f} "
                      f"{t['status']}")
    tr.write_line(f"{'TOTAL':<{width}}  {score:>5.1f} / {max_score:<5.1f}")
    if result.get("output"):
        tr.write_line(result["output"])
    tr.write_line(f"results written to {path}")
