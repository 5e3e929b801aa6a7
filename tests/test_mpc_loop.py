"""The learning loop end to end on the point-mass CMDP, the run folder, and resuming.

The end-to-end test is the one that can fail for the right reason: after a single
iteration (random data, one fit), MPC with the LEARNED model must reach the goal without
touching the hazard, which random actions do with negligible probability.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import course_lib
from course_lib.mpc import (
    COLUMNS,
    ActionRepeat,
    RandomAgent,
    RunConfig,
    RunFolder,
    evaluate,
    make_config,
    read_progress,
    run_episode,
    train,
)

PM = "course_lib/PointMass-v0"
# One iteration: 150 random episodes with each action held for 8 steps (so H = 6 looks
# 4.8 s ahead), a small net, a classifier cost head, random shooting with K = 200.
E2E = dict(env_id=PM, iterations=1, random_episodes=150, eval_episodes=5, action_repeat=8,
           horizon=6, samples=200, hidden_sizes=(128, 128), epochs=100, lr=1e-3,
           cost_head="classifier", planner="rs", progress=False, verbose=False, threads=1)


def _safe_success(row) -> bool:
    return row["goals"] >= 1 and row["ep_cost"] == 0


@pytest.mark.slow
def test_mpc_with_the_learned_model_reaches_the_goal_safely_after_one_iteration(tmp_path):
    result = train(make_config("fast", mode="interactive", **E2E), out=tmp_path / "run")
    evals = [r for r in result.rows if r["phase"] == "eval"]
    assert len(evals) == 5
    successes = sum(_safe_success(r) for r in evals)
    # Random actions, same env and action repeat: about 2% of episodes reach the goal with
    # no cost, so 3 of 5 by chance has probability ~1e-4.
    env = ActionRepeat(course_lib.make(PM), 8)
    random_rows = []
    for i in range(100):
        ep = run_episode(env, RandomAgent(env.action_space), seed=50_000 + i)
        random_rows.append({"goals": ep.goals, "ep_cost": ep.ep_cost})
    random_rate = np.mean([_safe_success(r) for r in random_rows])
    assert random_rate <= 0.06, random_rate
    assert successes >= 3, [(r["ep_return"], r["ep_cost"], r["goals"]) for r in evals]


def _tiny(**kw):
    values = dict(env_id=PM, iterations=2, random_episodes=3, episodes_per_iteration=2,
                  eval_episodes=1, max_episode_steps=30, horizon=4, samples=30,
                  hidden_sizes=(32, 32), epochs=2, progress=False, verbose=False, threads=1)
    values.update(kw)
    return make_config("fast", mode="interactive", **values)


def _core(rows):
    """What must match between an interrupted and an uninterrupted run (not timings)."""
    keys = ("iteration", "episode", "env_steps", "ep_return", "ep_cost", "goals",
            "train_loss", "val_loss", "phase", "ep_steps")
    def same(v):  # NaN (no fit yet) compares equal to itself here
        return None if isinstance(v, float) and np.isnan(v) else v

    return [tuple(same(r[k]) for k in keys) for r in rows]


def test_run_folder_has_everything_the_design_names(tmp_path):
    result = train(_tiny(), out=tmp_path / "run")
    run = RunFolder(result.folder)
    with open(run.path / "progress.csv", newline="") as f:
        header = next(csv.reader(f))
    assert header[: len(COLUMNS)] == COLUMNS and "phase" in header
    rows = read_progress(run.path)
    assert [r["phase"] for r in rows] == ["random"] * 3 + ["eval"] + ["mpc"] * 2 + ["eval"]
    assert [r["episode"] for r in rows] == list(range(1, 8))
    steps = [r["env_steps"] for r in rows if r["phase"] != "eval"]
    assert steps == sorted(steps) and steps[-1] == sum(r["ep_steps"] for r in rows
                                                       if r["phase"] != "eval")
    assert np.isnan(rows[0]["train_loss"]) and rows[3]["val_loss"] > 0
    assert json.loads((run.path / "config.json").read_text())["plan"]["samples"] == 30
    assert set(run.curves()) == {1, 2} and len(run.curves()[2]["train_loss"]) == 2
    assert run.checkpoint_path(1).exists() and run.checkpoint_path(2).exists()
    assert (run.figures / "learning_curves.png").exists()
    assert (run.figures / "return_cost.png").exists()
    summary = json.loads((run.path / "summary.json").read_text())
    assert summary["iteration"] == 2 and summary["episodes"] == 1
    with pytest.raises(FileExistsError, match="resume"):
        train(_tiny(), out=run.path)


def test_an_interrupted_run_resumes_with_nothing_lost_or_repeated(tmp_path):
    reference = train(_tiny(), out=tmp_path / "reference").rows
    for stop_after in (2, 4, 5):           # inside random phase, after the first fit, in MPC
        lines = []

        def interrupt(line, lines=lines, stop_after=stop_after):
            lines.append(line)
            if sum("/" in ln.split(":")[0] for ln in lines) >= stop_after:   # episode lines
                raise KeyboardInterrupt      # what Ctrl-C does in the middle of a run

        out = tmp_path / f"cut{stop_after}"
        with pytest.raises(KeyboardInterrupt):
            train(_tiny(verbose=True), out=out, log=interrupt)
        partial = read_progress(out)
        assert 0 < len(partial) < len(reference)
        resumed = train(out=out, resume=True, verbose=False).rows
        assert _core(resumed) == _core(reference)
        assert _core(read_progress(out)) == _core(reference)


def test_resume_can_extend_a_run_but_not_change_it(tmp_path):
    train(_tiny(iterations=1), out=tmp_path / "run")
    rows = train(out=tmp_path / "run", resume=True, iterations=2).rows
    assert max(r["iteration"] for r in rows) == 2
    assert RunFolder(tmp_path / "run").config().loop.iterations == 2
    with pytest.raises(ValueError, match="horizon"):
        train(out=tmp_path / "run", resume=True, horizon=9)
    with pytest.raises(FileNotFoundError, match="no run"):
        train(out=tmp_path / "nothing", resume=True)


def test_a_run_keeps_its_library_versions_and_a_resume_under_others_warns(tmp_path):
    import mujoco

    train(_tiny(iterations=1), out=tmp_path / "run")
    folder = RunFolder(tmp_path / "run")
    assert folder.versions()["mujoco"] == mujoco.__version__
    assert folder.version_changes() == {}
    (folder.path / "versions.json").write_text(
        json.dumps({**folder.versions(), "mujoco": "0.0.1"}))
    assert folder.version_changes() == {"mujoco": ("0.0.1", mujoco.__version__)}
    with pytest.warns(UserWarning, match="mujoco 0.0.1 -> "):
        train(out=folder.path, resume=True, iterations=2)


def test_algorithm_3_trains_on_the_newest_data_only(tmp_path):
    run = RunFolder(train(_tiny(replay_buffer=False), out=tmp_path / "run").folder)
    curves = run.curves()
    n_random = sum(r["decisions"] for r in read_progress(run.path) if r["phase"] == "random")
    n_mpc = sum(r["decisions"] for r in read_progress(run.path) if r["phase"] == "mpc")
    assert curves[1]["n_train"] + curves[1]["n_test"] == n_random
    assert curves[2]["n_train"] + curves[2]["n_test"] == n_mpc      # Algorithm 3
    run4 = RunFolder(train(_tiny(), out=tmp_path / "run4").folder)
    assert run4.curves()[2]["n_train"] + run4.curves()[2]["n_test"] == n_random + n_mpc


def test_evaluate_reports_return_and_cost(tmp_path):
    train(_tiny(iterations=1), out=tmp_path / "run")
    result = evaluate(tmp_path / "run", episodes=2)
    assert len(result["episodes"]) == 2 and result["iteration"] == 1
    assert np.isfinite(result["ep_return_mean"]) and result["ep_cost_mean"] >= 0
    assert (tmp_path / "run" / "evaluation.json").exists()
    with pytest.raises(ValueError, match="episodes"):
        evaluate(tmp_path / "run", episodes=0)
    with pytest.raises(ValueError, match="iteration"):
        evaluate(tmp_path / "run", iteration=5)


def test_a_run_folder_in_use_is_refused_and_a_stale_lock_taken_over(tmp_path):
    import os

    from course_lib.mpc.runfolder import run_lock

    with run_lock(tmp_path):
        with pytest.raises(FileExistsError, match=f"in use by process {os.getpid()}"):
            with run_lock(tmp_path):
                pass
    (tmp_path / ".lock").write_text("999999999")  # a process that does not exist
    with run_lock(tmp_path):
        assert (tmp_path / ".lock").read_text() == str(os.getpid())
    assert not (tmp_path / ".lock").exists()


def test_a_run_that_cannot_start_leaves_no_folder_and_a_failed_resume_changes_nothing(tmp_path):
    from course_lib.models import CheckpointError

    with pytest.raises(ValueError, match="env_kwargs"):
        train(_tiny(env_kwargs={"nosuch": 1}), out=tmp_path / "bad")
    assert not (tmp_path / "bad").exists()
    run = tmp_path / "run"
    train(_tiny(iterations=1), out=run)
    config = (run / "config.json").read_bytes()
    ckpt = run / "checkpoints" / "iter_001.pt"
    ckpt.write_bytes(ckpt.read_bytes()[:-10])
    with pytest.raises(CheckpointError, match="SHA-256"):
        train(out=run, resume=True, iterations=2, verbose=True)
    assert (run / "config.json").read_bytes() == config
    assert not (run / "episodes" / "iter_002").exists()


class _OneByOne(RunConfig):
    """The default random agent, named again: that turns off the batched random phase."""

    def random_agent(self, env):
        return RunConfig.random_agent(self, env)


def test_the_batched_random_phase_gives_the_rows_and_data_of_one_env_at_a_time(tmp_path):
    settings = dict(mode="ci", env_id="course_lib/SafePointGoal1-v0", verbose=False,
                    iterations=1, random_episodes=3, eval_episodes=1,
                    max_episode_steps=60, action_repeat=2, epochs=1)
    batched = make_config("fast", **settings)
    one = _OneByOne.from_dict(batched.to_dict())
    keys = ("episode", "env_steps", "ep_return", "ep_cost", "goals", "ep_steps", "decisions")
    rows = {}
    for name, config in (("batched", batched), ("one", one)):
        train(config, out=tmp_path / name)
        rows[name] = [{k: r[k] for k in keys} for r in read_progress(tmp_path / name)]
    assert rows["batched"] == rows["one"]
    for i in range(3):
        (_, a), (_, b) = (RunFolder(tmp_path / name).load_episode(1, "random", i)
                          for name in ("batched", "one"))
        for key in ("states", "actions", "rewards", "costs"):
            np.testing.assert_array_equal(a[key], b[key])
