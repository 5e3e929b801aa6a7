"""`python -m course_lib ...`: the command line.

Each command lives in its own module, which exposes ``register(subparsers)``: it adds its
parser and sets ``func`` (a callable taking the parsed args and returning an exit code).
Bad values exit with a one-line error, not a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Modules that contribute commands, in the order `--help` lists them.
COMMAND_MODULES = [
    "course_lib.commands.train",
    "course_lib.commands.record",
    "course_lib.commands.baseline",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m course_lib",
        description="Safe model-based RL course: train, evaluate, compare, demo, record.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name == name:  # that command is not part of this install
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run(build_parser(), argv)


def run(parser: argparse.ArgumentParser, argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run the chosen command; bad values exit with one line."""
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, FileExistsError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: the run folder keeps everything up to the last checkpoint",
              file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
