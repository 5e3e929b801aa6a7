"""Forks of a run (`course_lib_study.fork`): the same run from one of its iterations on,
with settings changed, through the function and through ``python -m course_lib_study
fork``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from course_lib.mpc import read_progress
from course_lib.mpc.loop import train
from course_lib.mpc.runfolder import RunFolder
from course_lib_study import StudyConfig, StudyModel, make_config
from course_lib_study.cli import main
from course_lib_study.fork import fork

PM = "course_lib/PointMass-v0"
TINY = ["--env", PM, "--preset", "fast", "--iterations", "1", "--random-episodes", "2",
        "--eval-episodes", "1", "--max-episode-steps", "20", "--epochs", "1",
        "--hidden-sizes", "16,16", "--samples", "20", "--threads", "1", "--no-progress", "--quiet"]


def _tiny(**kw):
    values = dict(env_id=PM, iterations=2, random_episodes=3, episodes_per_iteration=2,
                  eval_episodes=1, max_episode_steps=30, horizon=4, samples=30,
                  hidden_sizes=(32, 32), epochs=2, progress=False, verbose=False, threads=1)
    values.update(kw)
    return make_config("fast", mode="interactive", **values)


def _resume(folder):
    return train(out=folder, resume=True, config_class=StudyConfig).rows


def _core(rows):
    """What must match between two runs that share their episodes (not timings)."""
    keys = ("iteration", "episode", "env_steps", "ep_return", "ep_cost", "goals",
            "train_loss", "val_loss", "phase", "ep_steps")

    def same(v):  # NaN (no fit yet) compares equal to itself here
        return None if isinstance(v, float) and np.isnan(v) else v

    return [tuple(same(r[k]) for k in keys) for r in rows]


def _config(folder) -> StudyConfig:
    return RunFolder(folder).config(StudyConfig)


def test_a_fork_without_changes_continues_as_the_run_itself_would(tmp_path):
    reference = train(_tiny(iterations=3), out=tmp_path / "reference").rows
    train(_tiny(iterations=1), out=tmp_path / "source")
    fork(tmp_path / "source", tmp_path / "fork", 1, iterations=3)
    rows = _resume(tmp_path / "fork")
    assert _core(rows) == _core(reference)
    record = json.loads((tmp_path / "fork" / "fork.json").read_text())
    assert record == {"source": str(tmp_path / "source"), "iteration": 1,
                      "changes": {"iterations": 3}}


def test_a_fork_shares_the_iterations_before_it_and_changes_the_later_ones(tmp_path):
    source = train(_tiny(iterations=2), out=tmp_path / "source").rows
    fork(tmp_path / "source", tmp_path / "fork", 1, horizon=2, samples=5)
    rows = _resume(tmp_path / "fork")
    before = [r for r in source if r["iteration"] == 1]
    assert _core([r for r in rows if r["iteration"] == 1]) == _core(before)
    later = [r for r in rows if r["iteration"] == 2]
    assert len(later) == 3 and _core(later) != _core([r for r in source if r["iteration"] == 2])
    assert _config(tmp_path / "fork").plan.horizon == 2
    assert _config(tmp_path / "source").plan.horizon == 4     # the source is untouched
    assert _core(read_progress(tmp_path / "source")) == _core(source)


def test_a_fork_that_plans_with_a_value_fits_one_on_the_copied_mpc_episodes(tmp_path):
    train(_tiny(iterations=2), out=tmp_path / "source")
    assert StudyModel.load(RunFolder(tmp_path / "source").checkpoint_path(2)).value is None
    fork(tmp_path / "source", tmp_path / "fork", value_weight=1.0, value_discount=0.9)
    folder = RunFolder(tmp_path / "fork")
    assert StudyModel.load(folder.checkpoint_path(2)).value is not None
    assert (folder.path / "curves" / "value_002.json").exists()
    assert StudyModel.load(folder.checkpoint_path(1)).value is None
    # a fork of the fork with another discount gets a value of its own
    fork(folder.path, tmp_path / "again", value_discount=0.5)
    value = StudyModel.load(RunFolder(tmp_path / "again").checkpoint_path(2)).value
    assert value.discount == 0.5


def test_a_fork_refuses_what_would_not_match_the_copied_data(tmp_path):
    train(_tiny(iterations=1), out=tmp_path / "source")
    with pytest.raises(ValueError, match="seed"):
        fork(tmp_path / "source", tmp_path / "a", seed=3)
    with pytest.raises(ValueError, match="random_hold"):   # a study lever shapes the data too
        fork(tmp_path / "source", tmp_path / "a", random_hold=4)
    with pytest.raises(ValueError, match=r"\['hidden_sizes'\] needs refit=True"):
        fork(tmp_path / "source", tmp_path / "b", hidden_sizes=(8,))
    with pytest.raises(ValueError, match=r"\['separate_cost'\] needs refit=True"):
        fork(tmp_path / "source", tmp_path / "b", separate_cost=True)
    with pytest.raises(ValueError, match="horizn"):
        fork(tmp_path / "source", tmp_path / "c", horizn=3)
    with pytest.raises(ValueError, match=r"iteration: got 2.*\[1\]"):
        fork(tmp_path / "source", tmp_path / "d", 2)
    with pytest.raises(FileExistsError):
        fork(tmp_path / "source", tmp_path / "source", 1)
    assert not any((tmp_path / name).exists() for name in "abcd")


def test_a_refit_fork_changes_the_model_shape_and_replays_the_forked_evaluation(tmp_path):
    source = train(_tiny(iterations=2), out=tmp_path / "source").rows
    fork(tmp_path / "source", tmp_path / "fork", 1, refit=True, ensemble_size=2, iterations=2)
    folder = RunFolder(tmp_path / "fork")
    assert StudyModel.load(folder.checkpoint_path(1)).n_members == 2
    assert folder.count(1, "random") == RunFolder(tmp_path / "source").count(1, "random")
    assert folder.count(1, "eval") == 0  # the old model's evaluation is not the new one's
    record = json.loads((folder.path / "fork.json").read_text())
    assert record["refit"] is True and record["changes"] == {"ensemble_size": 2}
    rows = _resume(tmp_path / "fork")
    assert StudyModel.load(folder.checkpoint_path(2)).n_members == 2
    src_eval = [r for r in source if r["iteration"] == 1 and r["phase"] == "eval"]
    new_eval = [r for r in rows if r["iteration"] == 1 and r["phase"] == "eval"]
    assert len(new_eval) == len(src_eval)
    assert _core(new_eval) != _core(src_eval)  # another model on the same episode seeds
    assert _core([r for r in rows if r["phase"] == "random"]) == \
        _core([r for r in source if r["phase"] == "random"])
    # the same refit gives the same model and the same plans (deterministic)
    fork(tmp_path / "source", tmp_path / "again", 1, refit=True, ensemble_size=2, iterations=2)
    again = _resume(tmp_path / "again")
    assert _core(again) == _core(rows)
    with pytest.raises(ValueError, match="refit: got 'yes'"):
        fork(tmp_path / "source", tmp_path / "bad", 1, refit="yes")


# ------------------------------------------------------------------ the command
def test_fork_has_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["fork", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "usage" in out and "--refit" in out and "--at" in out


@pytest.mark.parametrize("args, name", [
    (["fork", "/no/such/run"], "no run"),
    (["fork", "/no/such/run", "--at", "x"], "--at"),
    (["fork", "/no/such/run", "--env", PM], "--env"),
    (["fork", "/no/such/run", "--horizon", "0"], "no run"),
])
def test_bad_values_give_one_line_and_exit_code_2(args, name, capsys, tmp_path):
    code = main([*args, "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("error:") and name in err, err
    assert "Traceback" not in err


def test_the_fork_command_continues_a_run_with_changed_settings(tmp_path, capsys):
    assert main(["train", *TINY, "--out", str(tmp_path / "src")]) == 0
    assert main(["fork", str(tmp_path / "src"), "--at", "1", "--out",
                 str(tmp_path / "new"), "--iterations", "2", "--episodes-per-iteration", "1",
                 "--horizon", "3", "--no-progress", "--quiet"]) == 0
    rows = read_progress(tmp_path / "new")
    assert [r["phase"] for r in rows] == ["random", "random", "eval", "mpc", "eval"]
    source = read_progress(tmp_path / "src")
    assert [r["ep_return"] for r in rows[:3]] == [r["ep_return"] for r in source]
    assert _config(tmp_path / "new").plan.horizon == 3
    capsys.readouterr()
    for bad, name in ((["--env", PM], "--env"), (["--at", "x"], "--at"),
                      (["--horizon", "0"], "horizon")):
        assert main(["fork", str(tmp_path / "src"), "--out", str(tmp_path / "x"), *bad]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and name in err, err
    assert not (tmp_path / "x").exists()
    # the model's shape changes only with --refit, which replays the forked evaluation
    assert main(["fork", str(tmp_path / "src"), "--out", str(tmp_path / "e"),
                 "--ensemble-size", "2", "--no-progress", "--quiet"]) == 2
    assert "needs refit=True (--refit)" in capsys.readouterr().err
    assert main(["fork", str(tmp_path / "src"), "--out", str(tmp_path / "e"),
                 "--ensemble-size", "2", "--refit", "--no-progress", "--quiet"]) == 0
    assert [r["phase"] for r in read_progress(tmp_path / "e")] == ["random", "random", "eval"]
    # --refit and --at belong to the fork alone: train has no such options
    capsys.readouterr()
    for option in (["--refit"], ["--at", "1"]):
        with pytest.raises(SystemExit) as exit_info:
            main(["train", *TINY, "--out", str(tmp_path / "r"), *option])
        assert exit_info.value.code == 2
        assert option[0] in capsys.readouterr().err
