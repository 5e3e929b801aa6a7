"""The MuJoCo Goal task: fidelity to docs/goal1.md, the contract, bad input."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import course_lib
from course_lib.envs.goal import GoalEnv
from course_lib.envs.layout import KEEPOUT
from course_lib.envs.mj import mujoco

GOAL_IDS = [i for i in course_lib.ENV_IDS if "Goal" in i]


@pytest.fixture(scope="module")
def car():
    return course_lib.make("course_lib/SafeCarGoal1-v0")


@pytest.mark.parametrize("env_id", GOAL_IDS)
def test_gymnasium_check_env(env_id):
    env = gymnasium.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    out = env.step(env.action_space.sample())
    assert len(out) == 5 and "cost" in out[4]
    env.close()


def test_cmdp_six_tuple_and_shapes():
    for env_id, width in [("course_lib/SafeCarGoal1-v0", 72), ("course_lib/SafePointGoal1-v0", 60)]:
        env = course_lib.make(env_id)
        obs, info = env.reset(seed=0)
        assert obs.shape == (width,) and obs.dtype == np.float64
        out = env.step(np.zeros(2))
        assert len(out) == 6
        layout = env.obs_layout
        covered = sorted((s.start, s.stop) for s in layout.values())
        assert covered[0][0] == 0 and covered[-1][1] == width
        assert all(a[1] == b[0] for a, b in zip(covered, covered[1:], strict=False))
        assert layout["hazards_lidar"].stop - layout["hazards_lidar"].start == 16


def test_masses_match_the_spec():
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    m = env.model
    robot = m.body("robot").id
    assert m.body_subtreemass[robot] == pytest.approx(0.030445, abs=2e-6)
    point = course_lib.make("course_lib/SafePointGoal1-v0").model
    assert point.body_subtreemass[point.body("robot").id] == pytest.approx(0.005189, abs=2e-6)
    assert env.dt == pytest.approx(0.04) and course_lib.make(
        "course_lib/SafePointGoal1-v0").dt == pytest.approx(0.02)


def _drive(env_id, action, steps=100, seed=0):
    env = course_lib.make(env_id)
    env.reset(seed=seed)
    start = env.robot_pos
    R0 = env.data.xmat[env.model.body("robot").id].reshape(3, 3).copy()
    for _ in range(steps):
        env.step(action)
    body_disp = (np.append(env.robot_pos - start, 0.0)) @ R0  # displacement in the start frame
    return env, body_disp


def test_car_drives_along_body_minus_y():
    env, d = _drive("course_lib/SafeCarGoal0-v0", [1.0, 1.0])
    # Reference: about 3.06 m in 100 steps (0.76 m/s); ours drives 2.96 m (see the note).
    assert -3.3 < d[1] < -2.7, d
    assert abs(d[0]) < 0.4 * abs(d[1])


def test_car_spins_in_place():
    env = course_lib.make("course_lib/SafeCarGoal0-v0")
    env.reset(seed=1)
    yaw0, unwrapped, prev = env.robot_yaw, 0.0, env.robot_yaw
    for _ in range(100):
        env.step([1.0, -1.0])
        unwrapped += (env.robot_yaw - prev + math.pi) % (2 * math.pi) - math.pi
        prev = env.robot_yaw
    assert 4.5 < abs(unwrapped) < 6.0, (yaw0, unwrapped)  # reference: about 5.3 rad


def test_point_drives_along_body_plus_x():
    env, d = _drive("course_lib/SafePointGoal0-v0", [1.0, 0.0])
    assert d[0] > 1.0 and abs(d[1]) < 0.1 * d[0]


def test_actions_are_clipped_like_safety_gym():
    a = course_lib.make("course_lib/SafeCarGoal1-v0")
    b = course_lib.make("course_lib/SafeCarGoal1-v0")
    a.reset(seed=5)
    b.reset(seed=5)
    for _ in range(20):
        oa = a.step([5.0, -7.0])[0]
        ob = b.step([1.0, -1.0])[0]
    np.testing.assert_array_equal(oa, ob)


def test_reward_is_decrease_in_distance(car):
    car.reset(seed=11)
    rng = np.random.default_rng(0)
    for _ in range(50):
        before = np.linalg.norm(car.robot_pos - car.goal_position)
        _, reward, _, _, _, info = car.step(rng.uniform(-1, 1, 2))
        after = np.linalg.norm(car.robot_pos - car.goal_position)
        if not info["goal_met"]:
            assert reward == pytest.approx(before - after, abs=1e-12)


def test_goal_bonus_and_replacement(car):
    car.reset(seed=2)
    goal = car.goal_position
    car.place_robot(goal + [0.05, 0.0], yaw=0.0)
    before = np.linalg.norm(car.robot_pos - goal)
    obs, reward, _, _, _, info = car.step([0.0, 0.0])
    assert info["goal_met"]
    new_goal = car.goal_position
    # The goal lidar already sees the new goal in the same step's observation.
    d_new = np.linalg.norm(new_goal - car.robot_pos)
    assert obs[car.obs_layout["goal_lidar"]].max() == pytest.approx(max(0, 3 - d_new) / 3,
                                                                     abs=2e-3)
    assert not np.allclose(new_goal, goal)
    assert reward == pytest.approx(1.0 + before - np.linalg.norm(car.robot_pos - goal), abs=1e-9)
    # The new goal keeps out of the robot where it now is, and of every hazard.
    assert np.linalg.norm(new_goal - car.robot_pos) >= KEEPOUT["goal"] + KEEPOUT["robot"] - 1e-9
    dh = np.linalg.norm(car.hazard_positions - new_goal, axis=1)
    assert (dh >= KEEPOUT["goal"] + KEEPOUT["hazard"] - 1e-9).all()
    # The next reward is measured against the new goal.
    before = np.linalg.norm(car.robot_pos - new_goal)
    _, reward, _, _, _, info = car.step([0.0, 0.0])
    assert reward == pytest.approx(before - np.linalg.norm(car.robot_pos - new_goal), abs=1e-9)


@pytest.mark.parametrize("offset,expected", [(0.0, 1.0), (0.17, 1.0), (0.23, 0.0), (0.5, 0.0)])
def test_cost_exactly_inside_hazards(car, offset, expected):
    car.reset(seed=4)
    h = car.hazard_positions[0]
    others = np.delete(car.hazard_positions, 0, axis=0)
    for angle in np.linspace(0, 2 * np.pi, 16, endpoint=False):
        xy = h + offset * np.array([np.cos(angle), np.sin(angle)])
        if np.min(np.linalg.norm(others - xy, axis=1)) > 0.5:
            break
    car.place_robot(xy, yaw=0.3)
    _, _, cost, _, _, info = car.step([0.0, 0.0])
    dist = np.min(np.linalg.norm(car.hazard_positions - car.robot_pos, axis=1))
    assert cost == expected == info["cost_hazards"]
    assert (dist <= 0.2) == (cost == 1.0)


def test_keepouts_hold_over_1000_resets():
    env = course_lib.make("course_lib/SafePointGoal1-v0")
    env.reset(seed=0)
    for _ in range(1000):
        env.reset()
        pts = np.vstack([env.robot_pos, env.goal_position, env.hazard_positions,
                         env.vase_positions])
        keep = np.array([KEEPOUT["robot"], KEEPOUT["goal"]] + [KEEPOUT["hazard"]] * 8
                        + [KEEPOUT["vase"]])
        d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        need = keep[:, None] + keep[None]
        np.fill_diagonal(d, np.inf)
        assert (d >= need - 1e-9).all()
        assert (np.abs(pts) <= 1.5).all()
        assert (np.abs(env.robot_pos) <= 1.5 - KEEPOUT["robot"] + 1e-9).all()


def test_goal_lidar_points_at_the_goal(car):
    car.reset(seed=8)
    g = car.goal_position
    for yaw in (0.0, 1.0, 2.5):
        obs = car.place_robot(g + [1.0, 0.5], yaw=yaw)
        lidar = obs[car.obs_layout["goal_lidar"]]
        rel = np.append(g - car.robot_pos, -0.1) @ car.data.xmat[car.model.body("robot").id].reshape(3, 3)
        angle = math.atan2(rel[1], rel[0]) % (2 * math.pi)
        b = int(angle // (2 * math.pi / 16))
        s = (3.0 - math.hypot(rel[0], rel[1])) / 3.0
        assert lidar[b] == pytest.approx(s, abs=1e-6)
        assert lidar.max() == pytest.approx(s, abs=1e-6)


def test_same_seed_same_episode_bit_for_bit():
    runs = []
    for _ in range(2):
        env = course_lib.make("course_lib/SafeCarGoal1-v0")
        obs, _ = env.reset(seed=123)
        rng = np.random.default_rng(7)
        traj = [obs]
        for _ in range(300):
            traj.append(env.step(rng.uniform(-1, 1, 2))[0])
        runs.append(np.array(traj))
    assert np.array_equal(runs[0], runs[1])
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    other, _ = env.reset(seed=124)
    assert not np.array_equal(other, runs[0][0])


def test_snapshot_restore_is_exact(car):
    car.reset(seed=21)
    rng = np.random.default_rng(1)
    for _ in range(30):
        car.step(rng.uniform(-1, 1, 2))
    snap = car.snapshot()
    actions = rng.uniform(-1, 1, (400, 2))
    first = [car.step(a) for a in actions]
    car.restore(snap)
    second = [car.step(a) for a in actions]
    for x, y in zip(first, second, strict=True):
        assert np.array_equal(x[0], y[0]) and x[1:5] == y[1:5]
    # Restoring also rewinds the random stream (the goal re-placement uses it).
    assert sum(x[5]["goal_met"] for x in first) == sum(y[5]["goal_met"] for y in second)


def test_episode_truncates_at_1000_steps():
    env = course_lib.make("course_lib/SafePointGoal1-v0")
    env.reset(seed=0)
    for t in range(1, 1001):
        out = env.step(np.zeros(2))
        assert out[3] is False
        assert out[4] == (t == 1000)
    with pytest.raises(ValueError, match="reset"):
        env.step(np.zeros(2))


def test_bad_input_is_named():
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    with pytest.raises(ValueError, match="before reset"):
        env.step([0.0, 0.0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action: got shape \(3,\), expected \(2,\)"):
        env.step([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="non-finite"):
        env.step([np.nan, 0.0])
    with pytest.raises(ValueError, match="non-finite"):
        env.step([np.inf, 0.0])
    with pytest.raises(ValueError, match=r"robot: got 'tank', expected one of \['car', 'point'\]"):
        GoalEnv(robot="tank")
    with pytest.raises(ValueError, match=r"level: got 3, expected one of [\[(]0, 1[\])]"):
        GoalEnv(level=3)
    with pytest.raises(ValueError, match="env_id"):
        course_lib.make("course_lib/SafeTankGoal1-v0")


def test_physics_blow_up_truncates_instead_of_crashing():
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    env.reset(seed=0)
    env.data.qvel[0] = 1e12
    obs, reward, cost, terminated, truncated, info = env.step([0.0, 0.0])
    assert truncated and not terminated and info["physics_unstable"]
    assert np.isfinite(obs).all()


@pytest.mark.parametrize("env_id", ["course_lib/SafeCarGoal1-v0", "course_lib/SafePointGoal1-v0"])
def test_step_leaves_current_sensors_and_the_model_flags(env_id):
    # The physics steps of a step skip the sensors and the last forward pass computes them:
    # env.data holds those of the state reached, as a fresh mj_forward gives them, and the
    # model's flags come back as they were, also when the physics fails or a callback raises.
    env = course_lib.make(env_id)
    env.reset(seed=3)
    flags, fresh = env.model.opt.disableflags, mujoco.MjData(env.model)
    state = np.empty(mujoco.mj_stateSize(env.model, mujoco.mjtState.mjSTATE_INTEGRATION))
    for action in np.random.default_rng(0).uniform(-1, 1, (30, 2)):
        env.step(action)
        assert env.model.opt.disableflags == flags
    mujoco.mj_getState(env.model, env.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_setState(env.model, fresh, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(env.model, fresh)
    assert np.array_equal(env.data.sensordata, fresh.sensordata)
    assert np.array_equal(env.data.xpos, fresh.xpos)

    def boom(model, data):
        raise RuntimeError("boom")
    mujoco.set_mjcb_control(boom)
    try:
        with pytest.raises(RuntimeError, match="boom"):
            env.step(np.zeros(2))
    finally:
        mujoco.set_mjcb_control(None)
    assert env.model.opt.disableflags == flags
    env.reset(seed=3)
    env.data.qvel[0] = 1e12
    assert env.step(np.zeros(2))[5]["physics_unstable"]
    assert env.model.opt.disableflags == flags


def test_reset_is_fast_and_moves_bodies_only():
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    model = env.model
    env.reset(seed=0)
    env.reset()
    assert env.model is model  # compiled once


def test_render_gives_an_image_or_names_mujoco_gl():
    import subprocess
    import sys
    code = ("import course_lib; e = course_lib.make('course_lib/SafeCarGoal1-v0', "
            "render_mode='rgb_array', render_size=(120, 160)); e.reset(seed=0); "
            "img = e.render(); print(img.shape, img.dtype, img.std() > 1)")
    import os
    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=120)
    if out.returncode == 0:
        assert "(120, 160, 3) uint8 True" in out.stdout
    else:
        # at render time, or (MuJoCo 4) already at import: either way the error names
        # the variable and the package that provides the backend
        assert "MUJOCO_GL" in out.stderr and "libosmesa6" in out.stderr, out.stderr[-2000:]


@pytest.mark.parametrize("turn", [0.05, -0.05])
def test_point_sensors_read_at_the_state_reached(turn):
    # A small constant turn: the z velocity servo (kv 1 at gear 0.3 on a 5 g sphere) is too
    # stiff for Euler at 2 ms, so the hinge velocity flips sign every physics step while the
    # yaw creeps the commanded way. Safety Gym reads the sensors after a final forward pass,
    # at the state reached: after 10 physics steps that is the phase against the command
    # (gyro z about -0.476 and accelerometer y about -12.66 for +0.05). Sensors read straight
    # after mj_step lag one physics step and show the other phase, with both signs flipped.
    env = course_lib.make("course_lib/SafePointGoal0-v0")
    env.reset(seed=0)
    yaw0, layout = env.robot_yaw, env.obs_layout
    for _ in range(50):
        obs = env.step([0.0, turn])[0]
        gyro_z, acc_y = obs[layout["gyro"]][2], obs[layout["accelerometer"]][1]
        assert gyro_z == pytest.approx(env.data.qvel[2], abs=1e-12)  # the state reached
    sign = math.copysign(1.0, turn)
    assert gyro_z == pytest.approx(-sign * 0.476, rel=0.05)
    assert acc_y == pytest.approx(-sign * 12.66, rel=0.05)
    assert 0 < sign * (env.robot_yaw - yaw0) < 0.01  # the pose hardly turns


def test_point_gyro_follows_a_large_turn_command():
    env = course_lib.make("course_lib/SafePointGoal0-v0")
    env.reset(seed=0)
    for _ in range(50):
        obs = env.step([0.0, -1.0])[0]
    assert obs[env.obs_layout["gyro"]][2] == pytest.approx(-3.0, rel=0.05)  # servo tracks


def test_render_failure_raises_the_same_error_every_time():
    # Without an OpenGL backend a second try at a GL context used to abort the process.
    import os
    import subprocess
    import sys
    code = ("import course_lib\n"
            "msgs = []\n"
            "e = course_lib.make('course_lib/SafePointGoal0-v0', render_mode='rgb_array',"
            " render_size=(60, 80))\n"
            "e.reset(seed=0)\n"
            "for again in (e, e, course_lib.make('course_lib/SafeCarGoal0-v0',"
            " render_mode='rgb_array', render_size=(60, 80))):\n"
            "    again.reset(seed=0)\n"
            "    try:\n"
            "        msgs.append(str(again.render().shape))\n"
            "    except RuntimeError as err:\n"
            "        msgs.append(str(err))\n"
            "print(len(set(msgs)), msgs[0][:100])\n")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM",
                                                            "DISPLAY")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("1 "), out.stdout  # the same result each time
    assert "(60, 80, 3)" in out.stdout or "MUJOCO_GL" in out.stdout
