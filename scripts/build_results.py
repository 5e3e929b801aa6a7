"""Rebuild docs/results.md from saved runs (no rerunning).

    .venv/bin/python scripts/build_results.py                       # from docs/runs
    .venv/bin/python scripts/build_results.py --collect runs/results  # copy finished runs first
    .venv/bin/python scripts/build_results.py --collect-study runs/study  # issue 10's study
"""

from __future__ import annotations

import argparse
from pathlib import Path

from course_lib.results_page import build_page, collect, page_commands

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--collect", default=None, help="copy run files from this folder first")
    parser.add_argument("--collect-study", default=None,
                        help="copy the study's runs and probe files from this folder first")
    parser.add_argument("--runs", default=str(ROOT / "docs" / "runs"))
    parser.add_argument("--out", default=str(ROOT / "docs" / "results.md"))
    parser.add_argument("--figures", default=str(ROOT / "docs" / "figures"))
    args = parser.parse_args(argv)
    if args.collect:
        collect(args.collect, args.runs)
    if args.collect_study:
        collect(args.collect_study, Path(args.runs) / "study")
    out = build_page(args.runs, args.out, args.figures, commands=page_commands(ROOT))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
