"""The vector envs give, to the last bit, what Gymnasium's SyncVectorEnv gives over the same
envs seeded the same way, and `random_episodes` what `run_episode` gives one by one."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import course_lib
from course_lib.envs.lidar import N_BINS
from course_lib.envs.vector import VectorCMDP, VectorGoalEnv, make_vector, random_episodes
from course_lib.mpc.agent import ActionRepeat, RandomAgent, run_episode


def _towards_goal(obs, layout, rng, n_actions):
    """Point: turn towards the goal lidar's brightest bin and drive; Car: random."""
    if n_actions != 2 or "goal_lidar" not in layout or obs.shape[1] != 60:
        return rng.uniform(-1.3, 1.3, (len(obs), n_actions))
    angle = (np.argmax(obs[:, layout["goal_lidar"]], axis=1) + 0.5) * 2 * np.pi / N_BINS
    return np.stack([np.where(np.cos(angle) > 0.5, 1.0, 0.1), np.sin(angle)], axis=1)


def _assert_same_infos(a: dict, b: dict, where):
    assert sorted(a) == sorted(b), (where, sorted(a), sorted(b))
    for key, value in a.items():
        if isinstance(value, dict):
            _assert_same_infos(value, b[key], where)
        elif key == "final_obs":
            for x, y in zip(value, b[key], strict=True):
                assert (x is None and y is None) or np.array_equal(x, y), (where, key)
        else:
            assert value.dtype == b[key].dtype and np.array_equal(value, b[key]), (where, key)


@pytest.mark.parametrize("env_id, n, nthread, steps", [
    ("course_lib/SafePointGoal1-v0", 4, 2, 90), ("course_lib/SafeCarGoal1-v0", 3, 1, 70),
    ("course_lib/SafeCarGoal0-v0", 2, 2, 40), ("course_lib/SafePointGoal0-v0", 2, "loop", 40),
    ("course_lib/PointMass-v0", 3, None, 60)])
def test_vector_env_is_sync_vector_env_bit_for_bit(env_id, n, nthread, steps):
    if nthread == "loop" or "Mass" in env_id:  # the plain loop (also Goal's without mujoco.batch)
        got = VectorCMDP(env_id, n, max_episode_steps=steps)
    else:
        got = make_vector(env_id, n, max_episode_steps=steps, nthread=nthread)
    want = gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.make(env_id, max_episode_steps=steps)] * n, autoreset_mode="SameStep")
    assert isinstance(got, gymnasium.vector.VectorEnv)
    assert got.single_observation_space == want.single_observation_space
    assert got.action_space == want.action_space
    obs, infos = got.reset(seed=11)
    obs_want, infos_want = want.reset(seed=11)
    assert np.array_equal(obs, obs_want)
    _assert_same_infos(infos, infos_want, "reset")
    layout, rng = got.envs[0].obs_layout, np.random.default_rng(5)
    ended = goals = 0
    for t in range(int(2.5 * steps)):
        actions = _towards_goal(obs, layout, rng, got.single_action_space.shape[0])
        if t == 7 and "Mass" not in env_id:  # break copy 1's physics: MuJoCo resets it
            data = got._qpos[1] if isinstance(got, VectorGoalEnv) else got.envs[1].data.qpos
            data[0] = want.envs[1].unwrapped.cmdp.data.qpos[0] = np.nan
        out, out_want = got.step(actions), want.step(actions)
        for x, y in zip(out[:4], out_want[:4], strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y), t
        _assert_same_infos(out[4], out_want[4], t)
        obs = out[0]
        if t == 7 and "Mass" not in env_id:
            assert out[4]["final_info"]["physics_unstable"][1] and out[3][1]
        ended += int((out[2] | out[3]).sum())
        goals += int(out[4].get("goal_met", np.zeros(1)).sum())
    assert ended >= 2 * n  # every env went through autoresets
    if env_id == "course_lib/SafePointGoal1-v0":
        assert goals >= 2  # and the goal was re-placed on the way


@pytest.mark.parametrize("env_id, k, max_steps", [
    ("course_lib/SafeCarGoal1-v0", 1, 40), ("course_lib/SafePointGoal1-v0", 3, 31),
    ("course_lib/PointMass-v0", 2, None)])
def test_random_episodes_are_run_episode_bit_for_bit(env_id, k, max_steps):
    seeds = [3, 17, 4, 99, 5]
    got = random_episodes(env_id, seeds, num_envs=2, action_repeat=k, max_steps=max_steps)
    for seed, ep in zip(seeds, got, strict=True):
        env = course_lib.make(env_id)
        env = ActionRepeat(env, k) if k > 1 else env
        want = run_episode(env, RandomAgent(env.action_space), seed=seed, max_steps=max_steps)
        for key in ("states", "actions", "next_states", "rewards", "costs", "dones",
                    "ep_return", "ep_cost", "goals", "env_steps"):
            assert np.array_equal(ep[key], getattr(want, key)), (seed, key)


def test_bad_input_is_refused():
    venv = make_vector("course_lib/SafePointGoal0-v0", 2, nthread=1)
    assert isinstance(venv, VectorGoalEnv)
    with pytest.raises(ValueError, match="before reset"):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions: got shape \(3, 2\), expected \(2, 2\)"):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        venv.step(np.array([[0.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="num_envs"):
        make_vector("course_lib/PointMass-v0", 0)
    with pytest.raises(ValueError, match="seed: got 3 seeds, expected 2"):
        venv.reset(seed=[1, 2, 3])
    for seed in ("abc", -1, 1.5, True):
        with pytest.raises(ValueError) as err:
            venv.reset(seed=seed)
        assert str(err.value) == f"seed: got {seed!r}, expected an integer >= 0 or None"
