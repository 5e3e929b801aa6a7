"""The Goal env's fast step against a plain reference step, to the last bit.

``reference_step`` is the env's step written the obvious way (the lidar as it was first
written, `reference_lidar`; fresh arrays; named sensors). With ``lag=True`` it reads the sensors and body poses that
``mj_step`` leaves behind, which is what the env did before it read them after a final
``mj_forward``; tests/data/goal_trajectories.npz holds that older env's numbers (the command
that made them is in tests/data/make_goal_trajectories.py). So: reference(lag=True) ==
recorded env, and env == reference(lag=False), both bit for bit, and the physics (qpos,
qvel) is the recorded one either way. pyproject.toml pins mujoco to the recording's version;
on a CPU where numpy's arctan2 rounds differently from the recording machine's (no AVX-512)
the recorded lidar entries are compared to rounding instead (see ARCTAN2_AS_RECORDED).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import course_lib
from course_lib.envs.goal import FRAME_SKIP
from course_lib.envs.lidar import MAX_DIST, N_BINS, pseudo_lidar
from course_lib.envs.mj import mujoco

DATA = Path(__file__).parent / "data"
sys.path.insert(0, str(DATA))
from make_goal_trajectories import SEED, record, script  # noqa: E402

KEYS = ("obs", "reward", "cost", "goal_met", "qpos", "qvel", "goal")
# numpy computes arctan2 (the lidars' angles) with its own AVX-512 code where the CPU has it,
# as the machine that recorded the numbers did, and with the C library's elsewhere; the two
# differ in the last bit for some inputs, such as these three (with the recording's results).
_Y, _X = np.array([1.8951213247291925, -1.946066276384646, -2.254300341002616]), np.array(
    [-0.7219349798287813, 2.496790859695632, -2.5572687830877956])
_ANGLES = [float.fromhex(h) for h in ("0x1.ef4cf323065aap+0", "-0x1.52fad558aed26p-1",
                                      "-0x1.35a45a2b747dcp+1")]
ARCTAN2_AS_RECORDED = np.array_equal(np.arctan2(_Y, _X), _ANGLES)


def reference_lidar(objects_xy, robot_pos, robot_xmat, group_sizes, n_bins=N_BINS,
                    max_dist=MAX_DIST):
    """The pseudo-lidar of docs/goal1.md as first written (before `Lidar` reused buffers)."""
    ego = (objects_xy - robot_pos[:2]) @ robot_xmat[:2, :2] - robot_pos[2] * robot_xmat[2, :2]
    x, y = ego[:, 0], ego[:, 1]
    dist = np.hypot(x, y)
    scaled = np.arctan2(y, x) * (n_bins / (2.0 * np.pi)) % n_bins
    bins = scaled.astype(np.intp) % n_bins
    alias = scaled - bins
    strength = np.maximum(max_dist - dist, 0.0) * (1.0 / max_dist)
    contrib = np.zeros((len(objects_xy), n_bins))
    rows = np.arange(len(objects_xy))
    contrib[rows, bins] = strength
    contrib[rows, (bins + 1) % n_bins] = alias * strength
    contrib[rows, bins - 1] = (1.0 - alias) * strength
    out, start = np.zeros((len(group_sizes), n_bins)), 0
    for g, size in enumerate(group_sizes):
        if size:
            out[g] = contrib[start:start + size].max(axis=0)
        start += size
    return out


def reference_observe(env) -> tuple[np.ndarray, float]:
    m, d = env.model, env.data
    parts = []
    for name, width in env.robot.sensors:
        value = d.sensor(name).data
        if width == 9:  # a ball joint's quaternion, observed as its rotation matrix
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, value)
            value = mat
        parts.append(np.array(value))
    robot = m.body("robot").id
    pos, xmat = d.xpos[robot].copy(), d.xmat[robot].reshape(3, 3).copy()
    vases = [d.qpos[m.jnt_qposadr[m.joint(f"vase{i}").id]:][:2] for i in range(env.n_vases)]
    objects = np.vstack([env.goal_position, env.hazard_positions, *vases])
    lidar = reference_lidar(objects, pos, xmat, (1, env.n_hazards, env.n_vases))
    diff = env.hazard_positions - pos[:2]
    cost = float((np.einsum("ij,ij->i", diff, diff) <= env.hazard_radius ** 2).any())
    return np.concatenate(parts + [lidar.reshape(3 * N_BINS)]), cost


def reference_step(env, action, *, lag: bool):
    """One env step, plainly: (obs, reward, cost, terminated, truncated, info)."""
    m, d = env.model, env.data
    d.ctrl[:] = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    mujoco.mj_step(m, d, nstep=FRAME_SKIP)
    if not lag:
        mujoco.mj_forward(m, d)
    env._steps += 1
    robot = d.xpos[m.body("robot").id]
    goal = env.goal_position
    dist = math.hypot(robot[0] - goal[0], robot[1] - goal[1])
    reward = env._last_dist - dist
    goal_met = dist <= env.goal_radius
    if goal_met:
        reward += 1.0
        env._place_goal()
        goal = env.goal_position
        dist = math.hypot(robot[0] - goal[0], robot[1] - goal[1])
    env._last_dist = dist
    obs, cost = reference_observe(env)
    truncated = env._steps >= env.max_episode_steps
    env._ready = not truncated
    info = {"goal_met": goal_met, "cost_hazards": cost}
    return obs, float(np.clip(reward, -10.0, 10.0)), cost, False, truncated, info


class ReferenceEnv:
    """A Goal env whose step (and reset observation) is `reference_step`."""

    def __init__(self, env_id: str, lag: bool):
        self.env, self.lag = course_lib.make(env_id), lag

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, **kwargs):
        _, info = self.env.reset(**kwargs)
        return reference_observe(self.env)[0], info

    def place_robot(self, xy, yaw):
        self.env.place_robot(xy, yaw)
        return reference_observe(self.env)[0]

    def step(self, action):
        return reference_step(self.env, action, lag=self.lag)


@pytest.fixture(scope="module")
def recorded():
    data = np.load(DATA / "goal_trajectories.npz")
    # pyproject.toml pins mujoco to the version the numbers were recorded with.
    assert str(data["mujoco_version"]) == mujoco.__version__, (
        f"recorded with mujoco {data['mujoco_version']}, this is {mujoco.__version__}: "
        "install the pinned version")
    return data


def _assert_same(a: dict, b: dict, keys=KEYS):
    for key in keys:
        assert np.array_equal(a[key], b[key]), f"{key} differs first at step " \
            f"{np.argwhere(np.asarray(a[key] != b[key]).reshape(len(a[key]), -1).any(1))[0]}"


@pytest.mark.parametrize("robot", ["car", "point"])
def test_reference_with_lag_is_the_recorded_env(robot, recorded):
    env = ReferenceEnv(f"course_lib/Safe{robot.capitalize()}Goal1-v0", lag=True)
    got, want = record(env, script(robot)), {k: recorded[f"{robot}_{k}"] for k in KEYS}
    if not ARCTAN2_AS_RECORDED:  # all else to the last bit; the lidars to rounding
        lidar = env.obs_layout["goal_lidar"].start
        np.testing.assert_allclose(got["obs"][:, lidar:], want["obs"][:, lidar:], atol=1e-12)
        got["obs"], want["obs"] = got["obs"][:, :lidar], want["obs"][:, :lidar]
    _assert_same(got, want)


@pytest.mark.parametrize("robot", ["car", "point"])
def test_env_keeps_the_recorded_physics(robot, recorded):
    got = record(course_lib.make(f"course_lib/Safe{robot.capitalize()}Goal1-v0"), script(robot))
    _assert_same(got, {k: recorded[f"{robot}_{k}"] for k in KEYS}, ("qpos", "qvel", "goal"))


@pytest.mark.parametrize("env_id", [i for i in course_lib.ENV_IDS if "Goal" in i])
def test_env_is_the_reference_bit_for_bit(env_id):
    robot = "point" if "Point" in env_id else "car"
    got = record(course_lib.make(env_id), script(robot))
    want = record(ReferenceEnv(env_id, lag=False), script(robot))
    _assert_same(got, want)
    assert got["goal_met"].any() and (got["cost"].any() or "Goal0" in env_id)


def test_float32_and_list_actions_match():
    a, b = (course_lib.make("course_lib/SafeCarGoal1-v0") for _ in range(2))
    a.reset(seed=SEED)
    b.reset(seed=SEED)
    for action in np.random.default_rng(3).uniform(-1.3, 1.3, (50, 2)).astype(np.float32):
        oa, ob = a.step(action)[0], b.step(action.tolist())[0]
        assert np.array_equal(oa, ob)


@pytest.mark.parametrize("groups", [(1, 8, 1), (1, 0, 0), (1, 8, 0), (0, 3, 2), (2, 0, 1)])
def test_lidar_is_the_reference_bit_for_bit(groups):
    rng = np.random.default_rng(sum(groups))
    n = sum(groups)
    for i in range(2000):
        objects = rng.uniform(-1.5, 1.5, (n, 2))
        pos = np.r_[rng.uniform(-1.5, 1.5, 2), rng.uniform(0.05, 0.15)]
        quat = np.r_[1.0, rng.normal(0, 0.03, 2), rng.normal(0, 1.0)]  # tilt and yaw
        xmat = np.zeros(9)
        mujoco.mju_quat2Mat(xmat, quat / np.linalg.norm(quat))
        xmat = xmat.reshape(3, 3)
        if i % 4 == 0 and n:  # dead ahead: the angle lands on a bin edge
            objects[0] = pos[:2] + xmat[:2, 0] * rng.uniform(0.2, 3.5)
        want = reference_lidar(objects, pos, xmat, groups)
        assert np.array_equal(pseudo_lidar(objects, pos, xmat, groups), want), (i, groups)
