"""The pytest plugin behind exercises/ (loaded by ``exercises/conftest.py``): the submission
in its own process, points, time limits, results JSON. Each exercise folder holds
``student.py`` (what the student edits), ``reference.py`` (the same functions written plainly
in numpy / torch, without the library; tests/test_exercise_references.py holds them against
it) and ``test_*.py`` graders that use the ``submission`` and ``reference`` fixtures.

``submission`` is not the module itself but a stand-in for it: every call crosses to a
worker process (course_lib/grading/worker.py), so nothing the submission does (patching
numpy or pytest, replacing this plugin's tables, an ``atexit`` hook, ``os._exit``, an endless
loop) reaches the tests, the points or the results, which all live in this process.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import tempfile
import time
from pathlib import Path

import pytest

from course_lib.grading.remote import GradingFault, Worker, capped

__all__ = ["grading_clock", "pytest_addoption", "pytest_collection_finish", "pytest_configure",
           "pytest_runtest_makereport", "pytest_sessionfinish", "pytest_terminal_summary",
           "reference", "submission"]

DEFAULT_TIME_LIMIT_S = 10.0   # per test, for the submission's own code only
# Starting Python and importing torch and a submission takes 3-4 s on an idle 2-core laptop
# and was measured at 12.5 s with the load near 11; imports get a limit of their own.
SETUP_LIMIT_S = 90.0
FLAG_MESSAGE = "flagged: the submission uses the library instead of its own code"


class State:
    """What one pytest run grades: the workers, the results, where they are written."""

    def __init__(self, config):
        self.config = config
        self.workers: dict[Path, Worker] = {}
        self.results: dict[str, dict] = {}
        self.path: Path | None = None
        self.written = False
        self.start = time.monotonic()

    def worker(self, folder: Path) -> Worker:
        if folder not in self.workers:
            for other in self.workers.values():       # one process at a time
                other.close()
            choice = self.config.getoption("--submission")
            if choice == "reference":
                path = folder / "reference.py"
            else:
                path = Path(choice).resolve() if choice else folder / "student.py"
            self.workers[folder] = Worker(
                path, folder.parent, Path(self.config.rootpath),
                setup_limit=float(self.config.getoption("--setup-limit")),
                preload=_imports(folder / "reference.py"))
            if not path.is_file():
                self.workers[folder].broken = f"submission: no file at {path}"
        return self.workers[folder]


def _imports(path: Path) -> list[str]:
    """The top-level modules the reference imports: loaded before the submission, inside
    the import limit, so that a test's first call does not pay for importing torch."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = {a.name.split(".")[0] for n in tree.body if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in tree.body
              if isinstance(n, ast.ImportFrom) and n.module and not n.level}
    return sorted(names - {"course_lib", "course_lib_study"})


def pytest_addoption(parser):
    group = parser.getgroup("grading")
    group.addoption("--submission", default=None,
                    help="file to grade instead of the folder's student.py, or 'reference' for "
                         "the folder's reference.py")
    group.addoption("--results-json", default=None,
                    help="where to write the Gradescope-style results (default: results.json "
                         "next to the graded exercise)")
    group.addoption("--time-limit", default=DEFAULT_TIME_LIMIT_S, type=float,
                    help="seconds the submission's code may run in one test, for tests without "
                         f"a time_limit marker (default {DEFAULT_TIME_LIMIT_S:g})")
    group.addoption("--setup-limit", default=SETUP_LIMIT_S, type=float,
                    help=f"seconds allowed for starting the worker and importing the submission "
                         f"(default {SETUP_LIMIT_S:g})")


def pytest_configure(config):
    # Grading never inherits a notebook's shortened budgets: the graders fix their own sizes.
    os.environ["COURSE_LIB_MODE"] = "grade"
    config.addinivalue_line("markers", "points(n): points this test is worth")
    config.addinivalue_line("markers", "time_limit(s): seconds the submission's code may run "
                                       f"in this test (default {DEFAULT_TIME_LIMIT_S:g})")
    config._grading = State(config)
    chosen = config.getoption("--results-json")
    if chosen:
        _set_path(config._grading, Path(chosen))


def _set_path(state: State, path: Path) -> None:
    """Fix where the results go and remove an older file there, so that a run that breaks
    can never leave an earlier score in place."""
    state.path = path
    path.unlink(missing_ok=True)


def pytest_collection_finish(session):
    state = session.config._grading
    exercises = {Path(item.path).parent for item in session.items}
    if state.path is None and exercises:
        base = Path(session.config.rootpath) / "exercises"
        _set_path(state, base / exercises.pop().name / "results.json" if len(exercises) == 1
                  else base / "results.json")


def _folder(request) -> Path:
    return Path(request.node.path).parent


@pytest.fixture(scope="module")
def submission(request):
    """The module under grade (student.py, a --submission file, or the reference), in its
    own process: ``submission.f(x)`` runs ``f`` there and brings back the result."""
    worker = request.config._grading.worker(_folder(request))
    yield worker.module
    worker.close()


@pytest.fixture(scope="module")
def reference(request):
    """The folder's reference.py (a plain implementation, held against the library by
    tests/test_exercise_references.py), to compare against, in the grader's process."""
    folder = _folder(request)
    spec = importlib.util.spec_from_file_location(
        f"_reference_{folder.name}", folder / "reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(autouse=True)
def grading_clock(request):
    """Starts the per-test clock; a worker stopped in an earlier test is started again here,
    in the setup, so that its imports do not count against this test."""
    if "submission" not in request.fixturenames:
        yield
        return
    request.getfixturevalue("submission")
    worker = request.config._grading.workers[_folder(request)]
    marker = request.node.get_closest_marker("time_limit")
    limit = float(marker.args[0]) if marker and marker.args else \
        float(request.config.getoption("--time-limit"))
    try:
        worker.begin_test(request.node.nodeid, limit)
    except GradingFault as err:
        pytest.fail(str(err), pytrace=False)
    yield
    worker.end_test()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    state = item.config._grading
    worker = state.workers.get(Path(item.path).parent)
    if worker is None:
        return
    marker = item.get_closest_marker("points")
    points = float(marker.args[0]) if marker and marker.args else 1.0
    entry = state.results.setdefault(item.nodeid, {
        "name": item.nodeid.split("::", 1)[-1], "exercise": Path(item.path).parent.name,
        "max_score": points, "score": 0.0, "status": "passed", "output": ""})
    problems = list(worker.faults) if report.when == "call" else []
    if worker.flags:
        problems.insert(0, f"{FLAG_MESSAGE} ({'; '.join(worker.flags[:5])})")
    if problems and report.passed and report.when == "call":
        report.outcome, report.longrepr = "failed", "\n".join(problems)
    if report.when == "call" and report.passed:
        entry["score"] = points
    if report.failed:
        entry["score"], entry["status"] = 0.0, "failed"
        text = report.longreprtext if hasattr(report, "longreprtext") else str(report.longrepr)
        entry["output"] = capped("\n".join([*problems, text]) if problems else text, 2048)
    if report.skipped:
        entry["status"] = "skipped"
    if report.when == "call" and worker.output.total:
        entry["output"] += f"\n--- the submission printed {worker.output.total} bytes:\n" \
                           f"{worker.output.text()}"


def _write_results(state: State) -> None:
    """Written once, by this process only, atomically (a temporary file, then a rename)."""
    if state.written or state.path is None:
        return
    state.written = True
    for worker in state.workers.values():
        worker.close()
    tests = list(state.results.values())
    flagged = {folder.name: w.flags for folder, w in state.workers.items() if w.flags}
    for t in tests:                     # a flag takes every point of that exercise
        if t["exercise"] in flagged and t["score"]:
            t["score"], t["status"] = 0.0, "failed"
            t["output"] = f"{FLAG_MESSAGE} ({'; '.join(flagged[t['exercise']][:5])})"
    notes = [f"import failed: {w.submission}: {w.broken}" for w in state.workers.values()
             if w.broken] + [f"flagged: {name}: {'; '.join(f[:10])}"
                             for name, f in flagged.items()]
    notes += [f"the submission printed while importing: {w.setup_output.text()}"
              for w in state.workers.values() if w.setup_output.total]
    result = {"score": sum(t["score"] for t in tests),
              "max_score": sum(t["max_score"] for t in tests),
              "execution_time": round(time.monotonic() - state.start, 3),
              "tests": [{k: t[k] for k in ("name", "score", "max_score", "status", "output")}
                        for t in tests]}
    if notes:
        result["output"] = capped("\n".join(notes), 8192)
    state.path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=state.path.parent, prefix=".results-", suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(result, f, indent=2)
    os.replace(tmp, state.path)
    state.summary = result


@pytest.hookimpl(tryfirst=True)
def pytest_sessionfinish(session, exitstatus):
    _write_results(session.config._grading)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    state = config._grading
    _write_results(state)
    if not state.results or not state.written:
        return
    tests, tr = state.summary["tests"], terminalreporter
    tr.section("points")
    width = max(len(t["name"]) for t in tests)
    for t in tests:
        tr.write_line(f"{t['name']:<{width}}  {t['score']:>5.1f} / {t['max_score']:<5.1f} "
                      f"{t['status']}")
    tr.write_line(f"{'TOTAL':<{width}}  {state.summary['score']:>5.1f} / "
                  f"{state.summary['max_score']:<5.1f}")
    if state.summary.get("output"):
        tr.write_line(state.summary["output"])
    tr.write_line(f"results written to {state.path}")
