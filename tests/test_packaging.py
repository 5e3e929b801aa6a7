"""The package builds as the README's set-up builds it, with no warning of its own
(a deprecated form in pyproject.toml is a build that stops working on a later setuptools)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_builds_without_a_warning_of_ours(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-cache-dir", "-w",
         str(tmp_path), str(ROOT)], capture_output=True, text=True, timeout=600)
    output = done.stdout + done.stderr
    assert done.returncode == 0, output[-3000:]
    ours = [line for line in output.splitlines()
            if "BuildBackendWarning" in line or "deprecated" in line.lower()
            or "SetuptoolsDeprecationWarning" in line]
    assert not ours, "\n".join(ours)
    wheel = next(tmp_path.glob("course_lib-*.whl"))
    import zipfile

    names = zipfile.ZipFile(wheel).namelist()
    assert any(n.startswith("course_lib/") for n in names)
    assert any(n.startswith("course_lib_study/") for n in names)  # installed by the same set-up
