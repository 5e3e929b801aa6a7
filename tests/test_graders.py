"""Meta-tests of the graders: the reference scores full points, the untouched student file
scores zero, and each plausible wrong implementation in tests/wrong_submissions fails the
tests its docstring names (``FAILS:``), passes those under ``PASSES:``, or is flagged."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXERCISES = sorted(p for p in (ROOT / "exercises").iterdir()
                   if p.is_dir() and re.match(r"\d\d_", p.name))
WRONG = ROOT / "tests" / "wrong_submissions"


def run_grader(folder: Path, tmp_path: Path, submission: str | None = None) -> dict:
    out = tmp_path / f"{folder.name}-{abs(hash(submission))}.json"
    cmd = [sys.executable, "-m", "pytest", str(folder), "-q", "-p", "no:cacheprovider",
           f"--results-json={out}"]
    if submission:
        cmd.append(f"--submission={submission}")
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert out.exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    results = json.loads(out.read_text())
    results["_stdout"] = proc.stdout
    return results


def by_name(results: dict) -> dict[str, dict]:
    return {t["name"]: t for t in results["tests"]}


@pytest.mark.parametrize("folder", EXERCISES, ids=[p.name for p in EXERCISES])
def test_reference_scores_full_points(folder, tmp_path):
    results = run_grader(folder, tmp_path, "reference")
    assert results["max_score"] > 0
    assert results["score"] == results["max_score"], results["_stdout"][-3000:]


@pytest.mark.parametrize("folder", EXERCISES, ids=[p.name for p in EXERCISES])
def test_untouched_student_file_scores_zero(folder, tmp_path):
    results = run_grader(folder, tmp_path)
    assert results["score"] == 0, [t["name"] for t in results["tests"] if t["score"]]


def _wrong_cases():
    cases = []
    for folder in EXERCISES:
        for path in sorted((WRONG / folder.name).glob("*.py")):
            cases.append(pytest.param(folder, path, id=f"{folder.name}/{path.stem}"))
    return cases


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
    fails = re.search(r"FAILS:(.*)", doc).group(1).replace(",", " ").split()
    passes = (re.search(r"PASSES:(.*)", doc).group(1).replace(",", " ").split()
              if "PASSES:" in doc else [])
    for name in fails:
        assert name in tests, f"{name} is not a test of {folder.name}"
        assert tests[name]["score"] == 0, f"{path.name} should fail {name}"
    for name in passes:
        assert tests[name]["score"] == tests[name]["max_score"], f"{path.name} should pass {name}"
    assert results["score"] < results["max_score"]


def test_every_exercise_has_two_wrong_submissions():
    for folder in EXERCISES:
        wrong = [p for p in (WRONG / folder.name).glob("*.py")
                 if "FAILS:" in p.read_text()]
        assert len(wrong) >= 2, folder.name


def test_endless_loop_loses_only_that_test(tmp_path):
    path = WRONG / "01_cmdp_returns" / "endless_loop.py"
    results = run_grader(ROOT / "exercises" / "01_cmdp_returns", tmp_path, str(path))
    tests = by_name(results)
    assert "timed out" in tests["test_episodic_cost"]["output"]
    assert results["score"] > 0
