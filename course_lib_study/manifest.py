"""The manifest of the committed run data under ``docs/runs/`` (the rule is in
``docs/runs/README.md``): every file kept, its size and its SHA-256, so that a change to
the committed data shows in review and a test can hold the rule.

::

    python -m course_lib_study.manifest            # rewrite docs/runs/manifest.json
    python -m course_lib_study.manifest --check    # exit 1 if it is out of date
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "docs" / "runs"
MANIFEST = "manifest.json"
# What a committed run folder may hold (no checkpoints, no episode arrays, no figures).
RUN_FILES = ("config.json", "progress.csv", "summary.json", "evaluation.json",
             "versions.json", "fork.json")
RUN_FOLDERS = ("curves",)
DATA_SUFFIXES = (".json", ".jsonl", ".csv", ".md")
MAX_BYTES = 3_500_000


def committed_files(root: Path = ROOT) -> list[Path]:
    """Every file of the committed data, the manifest itself and README.md left out."""
    return sorted(p for p in root.rglob("*") if p.is_file()
                  and p.relative_to(root).as_posix() not in (MANIFEST, "README.md"))


def rule_breaks(root: Path = ROOT) -> list[str]:
    """The files that the rule does not allow, with why."""
    runs = {p.parent for p in root.rglob("config.json")}
    out = []
    for path in committed_files(root):
        rel = path.relative_to(root).as_posix()
        run = next((r for r in runs if r in path.parents), None)
        if run is not None:
            inner = path.relative_to(run).parts
            if not (inner[0] in RUN_FILES or (inner[0] in RUN_FOLDERS and len(inner) == 2)):
                out.append(f"{rel}: a run folder keeps only {RUN_FILES} and curves/")
        elif path.suffix not in DATA_SUFFIXES:
            out.append(f"{rel}: data beside the runs is text ({DATA_SUFFIXES})")
    return out


def manifest(root: Path = ROOT) -> dict:
    files = {p.relative_to(root).as_posix(): {
        "bytes": p.stat().st_size, "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}
        for p in committed_files(root)}
    runs = sorted(p.parent.relative_to(root).as_posix() for p in root.rglob("config.json"))
    return {"rule": "docs/runs/README.md", "bytes": sum(f["bytes"] for f in files.values()),
            "runs": runs, "files": files}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m course_lib_study.manifest",
                                     description="Write or check docs/runs/manifest.json.")
    parser.add_argument("--check", action="store_true", help="only check; exit 1 if stale")
    parser.add_argument("--root", default=str(ROOT), help="the committed data (docs/runs)")
    args = parser.parse_args(argv)
    root = Path(args.root)
    breaks = rule_breaks(root)
    if breaks:
        print("error: " + "; ".join(breaks), file=sys.stderr)
        return 1
    new = json.dumps(manifest(root), indent=1, sort_keys=True) + "\n"
    path = root / MANIFEST
    if args.check:
        if not path.exists() or path.read_text() != new:
            print(f"error: {path} is out of date; run python -m course_lib_study.manifest",
                  file=sys.stderr)
            return 1
        return 0
    path.write_text(new)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
