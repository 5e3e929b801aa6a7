"""A sweep file's steps: commands (``python -m MODULE ARGS``) run once the trials their
arguments name are done, one after another in the file's order.

``{out}`` in an argument is the sweep's folder and ``{NAME}`` a value of the step's
``each`` table (one step per combination); a step waits for every trial whose folder
(``{out}/TRIAL``) its arguments or guards name. Guards, checked when the step's turn
comes: ``skip_if_exists`` (a non-empty file), ``skip_if_contains`` ([file, text]),
``only_if_exists`` (a path).
"""

from __future__ import annotations

import importlib.util
import itertools
import re
from dataclasses import dataclass, field
from pathlib import Path

STEP_KEYS = ("command", "each", "log", "skip_if_exists", "skip_if_contains", "only_if_exists")


def _where(key: str, value, expected: str) -> ValueError:
    return ValueError(f"{key}: got {value!r}, expected {expected}")


@dataclass
class Step:
    """A command run once its trials are done: ``python -m module *args``."""

    label: str
    module: str
    args: list
    log: str
    needs: list = field(default_factory=list)  # the trials it waits for
    skip_if_exists: str | None = None
    skip_if_contains: list | None = None
    only_if_exists: str | None = None



def read_steps(raw, out: Path, trials: list) -> list[Step]:
    """The [[step]] tables of a sweep file, each ``each`` combination one step."""
    if not isinstance(raw, list) or not all(isinstance(s, dict) for s in raw):
        raise _where("step", raw, "[[step]] tables")
    steps = []
    for i, entry in enumerate(raw):
        where = f"step {i + 1}"
        for key in entry:
            if key not in STEP_KEYS:
                raise ValueError(f"{where}: unknown key {key!r}; expected one of "
                                 f"{sorted(STEP_KEYS)}")
        command = entry.get("command")
        if (not isinstance(command, list) or not command
                or not all(isinstance(a, str) for a in command)):
            raise _where(f"{where}: command", command, "a list of strings: module, args...")
        try:
            found = importlib.util.find_spec(command[0])
        except (ImportError, ValueError):
            found = None
        if found is None:
            raise _where(f"{where}: command", command[0], "an importable module")
        each = entry.get("each", {})
        if not isinstance(each, dict) or not all(isinstance(v, list) for v in each.values()):
            raise _where(f"{where}: each", each, "a table of lists")
        for combo in itertools.product(*each.values()):
            values = {"out": str(out), **dict(zip(each, combo, strict=True))}
            steps.append(_step(where, entry, values, trials))
    return steps


def _step(where, entry, values, trials) -> Step:
    def fill(text):  # {out} and each's names; other braces (JSON) stay as they are
        def one(match):
            if match[1] not in values:
                raise _where(where, text, f"only the fields {sorted(values)} in braces")
            return str(values[match[1]])

        return re.sub(r"\{(\w+)\}", one, text)

    args = [fill(a) for a in entry["command"][1:]]
    guards = {k: fill(entry[k]) for k in ("skip_if_exists", "only_if_exists") if k in entry}
    contains = entry.get("skip_if_contains")
    if contains is not None:
        if not (isinstance(contains, list) and len(contains) == 2):
            raise _where(f"{where}: skip_if_contains", contains, "[file, text]")
        contains = [fill(contains[0]), fill(contains[1])]
    paths = [*args, *guards.values(), *(contains[:1] if contains else [])]
    root = values["out"] + "/"
    needs = sorted({t for t in trials for p in paths
                    if p == root + t or p.startswith(root + t + "/")})
    log = fill(entry.get("log", "{out}/steps.log"))
    label = " ".join([entry["command"][0], *args]).replace(root, "")
    return Step(label, entry["command"][0], args, log, needs, guards.get("skip_if_exists"),
                contains, guards.get("only_if_exists"))
