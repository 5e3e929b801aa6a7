"""`python -m course_lib_study ...`: the core's commands over the study's config and
presets, and the study's own (``fork`` and the report and study scripts)."""

from __future__ import annotations

import argparse
import importlib
import sys

from course_lib.cli import run
from course_lib.commands import train as core
from course_lib_study.config import StudyConfig, all_presets, make_config

SETTINGS = core.Settings(StudyConfig, all_presets(), make_config)

# Modules that add commands of the study, each with ``register(subparsers)``.
COMMAND_MODULES = ["course_lib_study.fork", "course_lib_study.reports.cli"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m course_lib_study",
        description="The Goal1 study: train with its levers and presets, fork runs, "
                    "rebuild its pages, run its measurements.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    core.register(sub, SETTINGS)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name == name:
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run(build_parser(), argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
