"""The study's scripts (`course_lib_study.scripts`) stay runnable: every module answers
``--help`` (so a broken import fails here) and the cheap ones run on tiny inputs (the
sweep files that call them are checked in tests/test_sweep.py)."""

from __future__ import annotations

import ast
import importlib
import json
from pathlib import Path

import pytest

from course_lib_study.scripts import SCRIPTS

HERE = Path(__file__).resolve().parents[1] / "scripts"
SHARED = {"__init__", "shared", "decoder_tally"}


def test_every_script_module_is_listed():
    found = {p.stem for p in HERE.glob("*.py")} - SHARED
    assert found == set(SCRIPTS)


@pytest.mark.parametrize("name", SCRIPTS)
def test_script_answers_help(name, capsys):
    module = importlib.import_module(f"course_lib_study.scripts.{name}")
    with pytest.raises(SystemExit) as stop:
        module.main(["--help"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.startswith(
        f"usage: python -m course_lib_study.scripts.{name}")


@pytest.mark.parametrize("path", sorted(HERE.glob("*.py")), ids=lambda p: p.stem)
def test_scripts_import_no_private_names_and_leave_sys_path_alone(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            private = [a.name for a in node.names if a.name.startswith("_")]
            assert not private, f"{path.name} imports {private} from {node.module}"
        if isinstance(node, ast.Attribute) and node.attr == "path":
            assert not (isinstance(node.value, ast.Name) and node.value.id == "sys"), \
                f"{path.name} edits sys.path"


def test_parse_settings():
    from course_lib_study.scripts.shared import parse_settings

    assert parse_settings("") == {}
    assert parse_settings('horizon=5,objective=feasibility,value_features=["a","b"]') == {
        "horizon": 5, "objective": "feasibility", "value_features": ["a", "b"]}
    assert parse_settings("shield=mpc,cost_margin=0.03,lidar_graded=true") == {
        "shield": "mpc", "cost_margin": 0.03, "lidar_graded": True}
    with pytest.raises(ValueError, match="expected k=v"):
        parse_settings("horizon")


def test_decoder_study_on_two_layouts(tmp_path, capsys):
    from course_lib_study.scripts import study_decode

    out = tmp_path / "decode.jsonl"
    assert study_decode.main(["--layouts", "2", "--poses", "3", "--out", str(out)]) == 0
    line = json.loads(out.read_text())
    assert line["poses"] == 6 and line["layouts"] == 2
    for name in ("peaks", "interval", "cover"):
        assert 0.0 <= line[f"{name}_recall"] <= 1.0
    # the cover holds every point the peaks give, so it finds at least as many hazards
    assert line["cover_hit"] >= line["peaks_hit"]


def test_lr_sweep_writes_one_curve_per_rate(tmp_path, capsys):
    from course_lib_study.scripts import lr_sweep

    out = tmp_path / "lr.json"
    assert lr_sweep.main(["--env", "course_lib/PointMass-v0", "--steps", "200", "--epochs",
                          "1", "--lrs", "1e-2,1e-4", "--hidden-sizes", "8",
                          "--out", str(out)]) == 0
    curves = json.loads(out.read_text())["curves"]
    assert sorted(curves) == ["0.0001", "0.01"]
    assert len(curves["0.01"]["train_loss"]) == 1
