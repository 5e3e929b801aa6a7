"""`python -m course_lib ...`: the command line.

Each command lives in its own module, which exposes ``register(subparsers)``: it adds its
parser and sets ``func`` (a callable taking the parsed args and returning an exit code).
Bad values exit with a one-line error, not a traceback.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import sys
import warnings

# Modules that contribute commands, in the order `--help` lists them.
COMMAND_MODULES = [
    "course_lib.commands.train",
    "course_lib.commands.demo",
    "course_lib.commands.record",
    "course_lib.commands.baseline",
    "course_lib.commands.sweep",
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
    with warnings.catch_warnings():  # a warning is one line too
        warnings.showwarning = lambda message, *_, **__: print(f"warning: {message}",
                                                               file=sys.stderr)
        try:
            return int(args.func(args) or 0)
        except (ValueError, OSError) as err:  # a bad value or file; the system's refusals
            print(f"error: {plain(err)}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("interrupted: the run folder keeps everything up to the last checkpoint",
                  file=sys.stderr)
            return 130


# The file system's errors in plain words (the rest keep the system's own).
_OS_WORDS = {errno.EACCES: "permission denied: you may not read or write it here",
             errno.EPERM: "the system does not allow this operation on it",
             errno.ENOSPC: "the disk is full", errno.EROFS: "the file system is read-only",
             errno.ENOENT: "does not exist", errno.EEXIST: "already exists",
             errno.ENOTDIR: "a file stands where a folder is needed",
             errno.EISDIR: "is a folder, expected a file",
             errno.ENAMETOOLONG: "the name is too long"}


def plain(err: Exception) -> str:
    """One line for an error: an OSError from the system as "PATH: what went wrong"."""
    if not isinstance(err, OSError) or err.errno is None:
        return str(err).splitlines()[0] if str(err) else type(err).__name__
    words = _OS_WORDS.get(err.errno, (err.strerror or "").lower() or type(err).__name__)
    where = " -> ".join(str(f) for f in (err.filename, err.filename2) if f is not None)
    return f"{where}: {words}" if where else words


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
