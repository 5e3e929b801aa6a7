"""Mutation testing of the exercise graders: how many small bugs in each reference do the
graders catch?

Each mutant is a copy of an exercise's reference.py with one change made by a Cosmic Ray
operator (an arithmetic or comparison operator swapped, a number moved by one, a `not`
added, a boolean flipped, a loop skipped, ...). It is graded like a student's file; a mutant
is *killed* when it loses a point. Mutants of lines that only check the arguments (an
``if ...: raise ValueError`` or an ``assert``) are not made: the graders give correct
input, and no docstring of student.py promises those errors.

    python benchmarks/mutate_references.py                    # every exercise
    python benchmarks/mutate_references.py 03_cem 04_safety_labels
    python benchmarks/mutate_references.py --out mutants.json  # the survivors, as JSON

Needs the dev extra's cosmic-ray. Grades in this process, one pytest run per mutant (a few
seconds each; the slow exercises are 06 and 08). Prints killed / total per exercise and
the diff of every survivor, for a person to judge equivalent or missed.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import difflib
import io
import json
import os
import sys
import tempfile
from pathlib import Path

import pytest
from cosmic_ray.mutating import mutate_code
from cosmic_ray.plugins import get_operator, operator_names

ROOT = Path(__file__).resolve().parents[1]
OPERATORS = [n for n in operator_names() if any(n.startswith(f"core/{k}") for k in (
    "ReplaceBinaryOperator_Add_Sub", "ReplaceBinaryOperator_Sub_Add",
    "ReplaceBinaryOperator_Mul_Div", "ReplaceBinaryOperator_Div_Mul",
    "ReplaceBinaryOperator_Pow_Mul", "ReplaceBinaryOperator_Mul_Add",
    "ReplaceBinaryOperator_BitAnd_BitOr", "ReplaceComparisonOperator", "AddNot",
    "NumberReplacer", "ReplaceAndWithOr", "ReplaceOrWithAnd", "ReplaceTrueWithFalse",
    "ReplaceFalseWithTrue", "ReplaceUnaryOperator_Delete", "ZeroIterationForLoop",
    "ReplaceBreakWithContinue"))]


def checking_lines(source: str) -> set[int]:
    """Lines that only check arguments: ``if ...: raise`` blocks, asserts, docstrings."""
    lines = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.If) and all(isinstance(b, ast.Raise) for b in node.body):
            lines.update(range(node.lineno, node.end_lineno + 1))
        elif isinstance(node, (ast.Assert, ast.Raise)):
            lines.update(range(node.lineno, node.end_lineno + 1))
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            lines.update(range(node.lineno, node.end_lineno + 1))
    return lines


def mutants(source: str):
    """(operator, occurrence, changed line, mutated source) for every mutant worth grading."""
    skip = checking_lines(source)
    for name in OPERATORS:
        operator = get_operator(name)()
        occurrence = 0
        while (mutated := mutate_code(source, operator, occurrence)) is not None:
            occurrence += 1
            changed = [i + 1 for i, (a, b) in enumerate(zip(source.splitlines(),
                                                           mutated.splitlines(), strict=False))
                       if a != b]
            if changed and changed[0] not in skip and mutated != source:
                yield name, occurrence - 1, changed[0], mutated


def grade(folder: Path, path: Path) -> dict:
    out = path.with_suffix(".json")
    saved = os.environ.get("COURSE_LIB_MODE")
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        pytest.main([str(folder), "-x", "-q", "-p", "no:cacheprovider", f"--submission={path}",
                     f"--results-json={out}"])
    if saved is None:
        os.environ.pop("COURSE_LIB_MODE", None)
    return json.loads(out.read_text())


def run(exercise: str, tmp: Path) -> dict:
    folder = ROOT / "exercises" / exercise
    source = (folder / "reference.py").read_text()
    killed, survivors = 0, []
    found = list(mutants(source))
    for name, occurrence, line, mutated in found:
        path = tmp / f"mutant_{exercise}.py"
        path.write_text(mutated)
        result = grade(folder, path)
        if result["score"] < result["max_score"]:
            killed += 1
        else:
            diff = [d for d in difflib.unified_diff(source.splitlines(), mutated.splitlines(),
                                                     lineterm="", n=0) if d[:1] in "+-"][2:]
            survivors.append({"operator": name, "occurrence": occurrence, "line": line,
                              "diff": diff})
    print(f"{exercise}: {killed} / {len(found)} mutants killed", flush=True)
    for s in survivors:
        print(f"  survived line {s['line']} ({s['operator']}): {' | '.join(s['diff'])}")
    return {"killed": killed, "total": len(found), "survivors": survivors}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("exercises", nargs="*")
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    names = args.exercises or sorted(p.name for p in (ROOT / "exercises").iterdir()
                                     if p.is_dir() and p.name[:2].isdigit())
    with tempfile.TemporaryDirectory() as tmp:
        report = {name: run(name, Path(tmp)) for name in names}
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
