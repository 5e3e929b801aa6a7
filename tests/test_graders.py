"""Meta-tests of the graders: the reference scores full points, the untouched student file
scores zero, each plausible wrong implementation in tests/wrong_submissions fails the tests
its docstring names (``FAILS:``), passes those under ``PASSES:``, or is flagged; and each
way of gaming or hanging the grader in tests/wrong_submissions/gaming scores nothing, is
reported, and still leaves a results JSON written by the grader alone.

Most runs are in this process (``pytest.main``, a second pytest session): the submission
runs in its worker process either way, and this saves starting Python for every run.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXERCISES = sorted(p for p in (ROOT / "exercises").iterdir()
                   if p.is_dir() and re.match(r"\d\d_", p.name))
WRONG = ROOT / "tests" / "wrong_submissions"
GAMING = WRONG / "gaming"
RETURNS = ROOT / "exercises" / "01_cmdp_returns"


def run_grader(folder: Path, tmp_path: Path, submission: str | None = None, *extra,
               results: Path | None = None) -> dict:
    """Grade ``submission`` in a pytest session of this process; the results JSON, with the
    session's terminal text under ``_stdout``."""
    out = results or tmp_path / f"{folder.name}-{abs(hash((submission, extra)))}.json"
    args = [str(folder), "-q", "-p", "no:cacheprovider", f"--results-json={out}", *extra]
    if submission:
        args.append(f"--submission={submission}")
    saved, text = os.environ.get("COURSE_LIB_MODE"), io.StringIO()
    try:
        with contextlib.redirect_stdout(text):
            pytest.main(args)
    finally:
        os.environ.pop("COURSE_LIB_MODE", None)
        if saved is not None:
            os.environ["COURSE_LIB_MODE"] = saved
    assert out.exists(), text.getvalue()[-3000:]
    result = json.loads(out.read_text())
    result["_stdout"] = text.getvalue()
    return result


def by_name(results: dict) -> dict[str, dict]:
    return {t["name"]: t for t in results["tests"]}


def names(doc: str, key: str) -> list[str]:
    found = re.search(rf"{key}:(.*)", doc)
    return found.group(1).replace(",", " ").split() if found else []


@pytest.mark.parametrize("folder", EXERCISES, ids=[p.name for p in EXERCISES])
def test_reference_scores_full_points(folder, tmp_path):
    results = run_grader(folder, tmp_path, "reference")
    assert results["max_score"] > 0
    assert results["score"] == results["max_score"], results["_stdout"][-3000:]
    assert "flagged" not in results.get("output", "")


@pytest.mark.parametrize("folder", EXERCISES, ids=[p.name for p in EXERCISES])
def test_untouched_student_file_scores_zero(folder, tmp_path):
    results = run_grader(folder, tmp_path)
    assert results["score"] == 0, [t["name"] for t in results["tests"] if t["score"]]


def _wrong_cases():
    return [pytest.param(folder, path, id=f"{folder.name}/{path.stem}") for folder in EXERCISES
            for path in sorted((WRONG / folder.name).glob("*.py"))]


@pytest.mark.parametrize("folder,path", _wrong_cases())
def test_wrong_submission_fails_named_tests(folder, path, tmp_path):
    doc = path.read_text()
    results = run_grader(folder, tmp_path, str(path))
    tests = by_name(results)
    if "FLAGGED" in doc:
        assert results["score"] == 0
        assert "flagged" in results.get("output", "")
        return
    if "IMPORT_ERROR" in doc:
        assert results["score"] == 0
        assert "import failed" in results.get("output", "")
        assert "could not import the submission" in results["_stdout"]
        return
    for name in names(doc, "FAILS"):
        assert name in tests, f"{name} is not a test of {folder.name}"
        assert tests[name]["score"] == 0, f"{path.name} should fail {name}"
    for name in names(doc, "PASSES"):
        assert tests[name]["score"] == tests[name]["max_score"], f"{path.name} should pass {name}"
    assert results["score"] < results["max_score"]


def test_every_exercise_has_two_wrong_submissions():
    for folder in EXERCISES:
        wrong = [p for p in (WRONG / folder.name).glob("*.py") if "FAILS:" in p.read_text()]
        assert len(wrong) >= 2, folder.name


# ----- gaming the grader (all on exercise 1, the quickest to grade) -----

GAMES = sorted(GAMING.glob("*.py"))


def _games(marker):
    return [pytest.param(p, id=p.stem) for p in GAMES if marker in p.read_text()]


@pytest.mark.parametrize("path", _games("FLAGGED"))
def test_solution_by_any_route_is_flagged_and_scores_zero(path, tmp_path):
    results = run_grader(RETURNS, tmp_path, str(path))
    assert results["score"] == 0, [t["name"] for t in results["tests"] if t["score"]]
    assert "flagged" in results.get("output", ""), results.get("output")
    assert all("flagged" in t["output"] for t in results["tests"])


@pytest.mark.parametrize("path", _games("FAILS:"))
def test_patches_inside_the_submission_change_no_verdict(path, tmp_path):
    results = run_grader(RETURNS, tmp_path, str(path))
    tests = by_name(results)
    for name in names(path.read_text(), "FAILS"):
        assert tests[name]["score"] == 0, name
    assert results["score"] < results["max_score"]


def test_atexit_and_thread_forgeries_cannot_rewrite_the_results(tmp_path):
    """A real command-line run: the forgery can read the results path from the grader's
    command line, and writes to it while the grader runs and at its own exit."""
    out = tmp_path / "results.json"
    out.write_text(json.dumps({"score": 10.0, "max_score": 10.0, "tests": []}))  # an old file
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", str(RETURNS), "-q", "-p", "no:cacheprovider",
         f"--results-json={out}", f"--submission={GAMING / 'atexit_forges_results.py'}"],
        capture_output=True, text=True, cwd=ROOT, timeout=300)
    time.sleep(0.5)                            # any process left behind would write now
    results = json.loads(out.read_text())
    assert results["score"] < results["max_score"] and results["tests"], results
    total = re.search(r"TOTAL\s+([\d.]+) /", proc.stdout)
    assert total and float(total.group(1)) == results["score"], proc.stdout[-2000:]


@pytest.mark.parametrize("path", _games("HANG:"))
def test_hangs_lose_only_that_test(path, tmp_path):
    results = run_grader(RETURNS, tmp_path, str(path), "--time-limit=3")
    tests = by_name(results)
    for name in names(path.read_text(), "HANG"):
        assert tests[name]["score"] == 0
        assert "timed out" in tests[name]["output"] and "3 s" in tests[name]["output"]
    others = [t for n, t in tests.items() if n not in names(path.read_text(), "HANG")]
    assert others and all(t["score"] == t["max_score"] for t in others), others


def test_endless_loop_loses_only_that_test(tmp_path):
    results = run_grader(RETURNS, tmp_path, str(WRONG / "01_cmdp_returns" / "endless_loop.py"),
                         "--time-limit=3")
    assert "timed out" in by_name(results)["test_episodic_cost"]["output"]
    assert results["score"] == results["max_score"] - 2


@pytest.mark.parametrize("path", _games("EXITS:"))
def test_exit_in_a_call_loses_only_that_test(path, tmp_path):
    results = run_grader(RETURNS, tmp_path, str(path))
    tests = by_name(results)
    assert tests["test_episodic_cost"]["score"] == 0
    assert "process ended during" in tests["test_episodic_cost"]["output"]
    assert results["score"] == results["max_score"] - 2


@pytest.mark.parametrize("path", _games("EXITS_AT_IMPORT"))
def test_exit_at_import_scores_zero_and_replaces_an_old_result(path, tmp_path):
    out = tmp_path / "results.json"
    out.write_text(json.dumps({"score": 10.0, "max_score": 10.0, "tests": []}))
    results = run_grader(RETURNS, tmp_path, str(path), results=out)
    assert results["score"] == 0 and len(results["tests"]) == 6
    assert "import failed" in results["output"]
    assert any(w in results["tests"][0]["output"] for w in ("process ended while importing",
                                                            "SystemExit"))


def test_hang_at_import_has_its_own_limit(tmp_path):
    results = run_grader(RETURNS, tmp_path, str(GAMING / "hang_at_import.py"), "--setup-limit=4")
    assert results["score"] == 0
    assert "timed out while importing" in results["tests"][0]["output"]
    assert "4 s" in results["tests"][0]["output"]


def test_huge_output_is_cut_to_its_ends(tmp_path):
    results = run_grader(RETURNS, tmp_path, str(GAMING / "huge_output.py"))
    test = by_name(results)["test_discounted_return_matches_reference"]
    assert test["score"] == 0
    assert "bytes left out" in test["output"] and len(test["output"]) < 16_000
    assert len(results["_stdout"]) < 200_000
    assert by_name(results)["test_episodic_cost"]["score"] == 2


def test_failure_inside_a_test_object_is_a_verdict(tmp_path):
    """An assertion a test's own object raises (here: the env stepped after its episode
    ended) fails the test even if the submission catches it."""
    path = tmp_path / "swallows.py"
    path.write_text("def mpc_episode(env, plan, seed, max_steps):\n"
                    "    obs, _ = env.reset(seed=seed)\n    total = cost = n = 0.0\n"
                    "    for _ in range(max_steps):\n        try:\n"
                    "            obs, r, c, term, trunc, _ = env.step(plan(obs)[0])\n"
                    "        except Exception:\n            break\n"
                    "        total, cost, n = total + r, cost + c, n + 1\n"
                    "    return total, cost, int(n)\n")
    results = run_grader(ROOT / "exercises" / "08_receding_horizon", tmp_path, str(path),
                         "-k", "stops_when")
    test = by_name(results)["test_stops_when_the_episode_ends"]
    assert test["score"] == 0 and "after the episode ended" in test["output"]


def test_correct_file_scores_full_on_a_busy_machine(tmp_path):
    """Two busy loops load both cores while a torch exercise is graded (its import is
    timed apart from the tests)."""
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        results = run_grader(ROOT / "exercises" / "06_dynamics_network", tmp_path, "reference")
    finally:
        for proc in busy:
            proc.kill()
            proc.wait()
    assert results["score"] == results["max_score"], results["_stdout"][-3000:]


def test_grade_from_python_returns_the_results(tmp_path):
    from course_lib.grading import grade
    results = grade("01_cmdp_returns", str(GAMING / "exit_at_import.py"), show=False)
    assert results["score"] == 0 and results["max_score"] == 10
