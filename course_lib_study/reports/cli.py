"""``python -m course_lib_study page``: rebuild docs/results.md, its figures and
docs/runs/study/targets.json (the presets against the target, as data) from the committed
run folders under docs/runs/ (nothing is rerun).

::

    python -m course_lib_study page                           # rewrite page, figures, targets
    python -m course_lib_study page --check                   # exit 1 if page or targets stale
    python -m course_lib_study page --collect runs/results    # copy finished runs in first
    python -m course_lib_study page --collect-study runs/study
"""

from __future__ import annotations

import tempfile
from pathlib import Path

# The repository the package sits in (docs/ beside it).
ROOT = Path(__file__).resolve().parents[2]


def cmd_page(args) -> int:
    from course_lib_study.reports.results_page import (
        build_page,
        collect,
        page_commands,
        page_differences,
        page_targets,
        page_text,
        targets_differences,
    )

    docs = Path(args.root) / "docs"
    runs = Path(args.runs) if args.runs else docs / "runs"
    out = Path(args.out) if args.out else docs / "results.md"
    figures = Path(args.figures) if args.figures else docs / "figures"
    if not runs.is_dir():
        raise FileNotFoundError(f"--runs: {runs} is not a folder of run folders")
    if args.check:
        if args.collect or args.collect_study:
            raise ValueError("--check: compares the page as it is; drop --collect and "
                             "--collect-study")
        with tempfile.TemporaryDirectory() as tmp:  # the figures, not compared
            text = page_text(runs, out, figures, page_commands(), save_figures_in=tmp)
        stale = 0
        targets = page_targets(runs)
        for path, diff in ((out, page_differences(out, text)),
                           (targets and targets[0], targets_differences(runs))):
            if diff:
                print("\n".join(diff))
                print(f"{path}: out of date with {runs}; rebuild it with "
                      "python -m course_lib_study page")
                stale = 1
        if not stale:
            print(f"{out}: up to date with {runs} (the line naming the commit aside)"
                  + (f"; {targets[0]}: up to date" if targets else ""))
        return stale
    if args.collect:
        collect(args.collect, runs)
    if args.collect_study:
        collect(args.collect_study, runs / "study")
    print(f"wrote {build_page(runs, out, figures, commands=page_commands())}")
    if (targets := page_targets(runs)) is not None:
        print(f"wrote {targets[0]}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "page", help="rebuild docs/results.md from the committed runs",
        description="Rebuild docs/results.md, its figures and docs/runs/study/targets.json "
                    "from the run folders under docs/runs/, without rerunning anything; "
                    "--check only compares.")
    p.add_argument("--check", action="store_true",
                   help="write nothing: rebuild the page and targets.json in memory and "
                        "exit 1, showing the difference, if either is not what is committed "
                        "(the line naming the commit aside; the figures are not compared)")
    p.add_argument("--collect", default=None, metavar="DIR",
                   help="copy the small files of the finished runs in DIR into the runs "
                        "folder first")
    p.add_argument("--collect-study", default=None, metavar="DIR",
                   help="copy the study's runs and probe files in DIR into RUNS/study first")
    p.add_argument("--root", default=str(ROOT),
                   help="the repository whose docs/ to use (default: the one the package "
                        "is in)")
    p.add_argument("--runs", default=None, help="the run folders (default ROOT/docs/runs)")
    p.add_argument("--out", default=None, help="the page (default ROOT/docs/results.md)")
    p.add_argument("--figures", default=None,
                   help="the page's figures (default ROOT/docs/figures)")
    p.set_defaults(func=cmd_page)
