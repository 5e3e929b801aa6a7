"""The TRPO baseline writes the MPC runs' progress.csv columns and resumes from its folder."""

from __future__ import annotations

import pytest

pytest.importorskip("sb3_contrib")

from course_lib.baselines import TRPOConfig, converged_value, train_trpo  # noqa: E402
from course_lib.mpc.runfolder import COLUMNS, read_progress  # noqa: E402


def test_trpo_writes_the_same_columns_and_resumes(tmp_path):
    cfg = TRPOConfig(env_id="course_lib/PointMass-v0", total_steps=600, n_steps=200,
                     batch_size=50, seed=0)
    assert cfg.envs == 1 and TRPOConfig().envs == 16  # the Goal envs run 16 copies at once
    assert TRPOConfig(total_steps=2048).envs == 1  # but a tiny run still ends episodes
    out = train_trpo(tmp_path / "trpo", cfg, progress=False)
    header = (out / "progress.csv").read_text().splitlines()[0].split(",")
    assert header[:len(COLUMNS)] == COLUMNS
    rows = read_progress(out)
    assert len(rows) >= 2 and rows[-1]["env_steps"] >= 400
    assert all(r["ep_cost"] >= 0 for r in rows)
    steps = [r["env_steps"] for r in rows]
    assert steps == sorted(steps)
    # Extending the run resumes from the checkpoint: no episode is repeated.
    train_trpo(out, TRPOConfig(env_id="course_lib/PointMass-v0", total_steps=1000, n_steps=200,
                               batch_size=50), progress=False)
    more = read_progress(out)
    assert len(more) > len(rows)
    assert [r["episode"] for r in more] == list(range(len(more)))
    key = lambda r: (r["episode"], r["env_steps"], r["ep_return"], r["ep_cost"])  # noqa: E731
    assert [key(r) for r in more[: len(rows)]] == [key(r) for r in rows]
    assert isinstance(converged_value(out, "ep_return"), float)


def test_trpo_config_is_validated():
    with pytest.raises(ValueError, match="total_steps"):
        TRPOConfig(total_steps=0).validate()


def test_trpo_steps_several_goal_envs_at_once(tmp_path):
    cfg = TRPOConfig(env_id="course_lib/SafePointGoal0-v0", total_steps=3000, n_steps=1200,
                     batch_size=200, n_envs=3)
    rows = read_progress(train_trpo(tmp_path / "trpo", cfg, progress=False))
    # 1000-step episodes on 3 copies: each copy ends one at 3000 steps in all.
    assert [r["env_steps"] for r in rows] == [3000] * 3
    assert [r["episode"] for r in rows] == [0, 1, 2]
    assert len({r["ep_return"] for r in rows}) == 3  # three different episodes
