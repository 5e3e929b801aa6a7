"""Run a grader from Python (a notebook cell) in a subprocess and return its results."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

EXERCISES_DIR = Path(__file__).resolve().parents[2] / "exercises"


def grade(exercise: str, submission: str | None = None, *, timeout_s: float = 600.0,
          show: bool = True) -> dict:
    """Grade one exercise folder (e.g. ``"02_random_shooting"``); returns the results dict.
    ``submission``: None (the folder's student.py), a path, or ``"reference"``."""
    folder = EXERCISES_DIR / exercise
    if not folder.is_dir():
        known = sorted(p.name for p in EXERCISES_DIR.iterdir() if p.is_dir()) \
            if EXERCISES_DIR.is_dir() else []
        raise ValueError(f"exercise: got {exercise!r}, expected one of {known}")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "results.json"
        cmd = [sys.executable, "-m", "pytest", str(folder), "-q", "-p", "no:cacheprovider",
               f"--results-json={out}", *([f"--submission={submission}"] if submission else [])]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s,
                              cwd=EXERCISES_DIR.parent)
        if not out.exists():
            raise RuntimeError(f"the grader did not run:\n{proc.stdout[-3000:]}\n"
                               f"{proc.stderr[-2000:]}")
        results = json.loads(out.read_text())
    if show:
        for t in results["tests"]:
            mark = "ok " if t["score"] == t["max_score"] else "-- "
            print(f"{mark}{t['name']:<50} {t['score']:>4.1f} / {t['max_score']:.1f}")
        print(f"score: {results['score']:.1f} / {results['max_score']:.1f}")
        if results.get("output"):
            print(results["output"])
    return results
