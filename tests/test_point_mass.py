"""The point-mass CMDP (thesis 1.1, 1.3): contract, physics, reward, cost, the exact model."""

import warnings

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import course_lib
from course_lib.cmdp.base import GymnasiumAdapter
from course_lib.envs.point_mass import PointMassEnv
from course_lib.protocols import BatchedModel, Prediction


def _random_states(env, n, rng):
    L = env.arena_half_width
    pos = rng.uniform(-L, L, size=(n, 2))
    vel = rng.uniform(-env.max_speed, env.max_speed, size=(n, 2))
    return np.concatenate([pos, vel], axis=1)


def _step_from(env, state, action):
    env.reset(seed=0)
    env.set_state(state)
    return env.step(action)


# ------------------------------------------------------------------ contract
def test_gymnasium_check_env_passes():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(GymnasiumAdapter(PointMassEnv()), skip_render_check=True)


def test_registered_id_runs_a_truncated_episode():
    env = gymnasium.make("course_lib/PointMass-v0")
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float64 and obs.shape == (4,)
    env.action_space.seed(0)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert "cost" in info
        steps += 1
    assert truncated and steps == 200
    assert isinstance(course_lib.make("course_lib/PointMass-v0"), PointMassEnv)


def test_attributes_the_lessons_use():
    env = PointMassEnv()
    obs, _ = env.reset(seed=3)
    assert env.obs_layout == {"position": slice(0, 2), "velocity": slice(2, 4)}
    np.testing.assert_array_equal(env.robot_pos, obs[env.obs_layout["position"]])
    assert env.goal_position.tolist() == [1.5, 0.0] and env.goal_radius == 0.3
    assert env.hazard_positions.shape == (1, 2) and env.hazard_radii.tolist() == [0.5]
    assert env.dt == 0.1


def test_reset_samples_the_start_square_at_rest():
    env = PointMassEnv()
    starts = np.array([env.reset(seed=s)[0] for s in range(100)])
    assert (np.abs(starts[:, :2] - env.start) <= env.start_spread).all()
    assert (starts[:, 2:] == 0).all()
    assert len(np.unique(starts[:, 0])) == 100  # different seeds, different starts


@pytest.mark.parametrize("noise_std", [0.0, 0.05])
def test_same_seed_and_actions_give_identical_observations(noise_std):
    actions = np.random.default_rng(0).uniform(-1, 1, size=(60, 2))
    runs = []
    for _ in range(2):
        env = PointMassEnv(noise_std=noise_std)
        obs = [env.reset(seed=5)[0]] + [env.step(a)[0] for a in actions]
        runs.append(np.array(obs))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_snapshot_restore_replays_exactly_with_noise():
    env = PointMassEnv(noise_std=0.05)
    env.reset(seed=1)
    for _ in range(10):
        env.step([0.5, 0.2])
    snap = env.snapshot()
    first = np.array([env.step([1.0, -1.0])[0] for _ in range(10)])
    env.restore(snap)
    np.testing.assert_array_equal(np.array([env.step([1.0, -1.0])[0] for _ in range(10)]),
                                  first)


# ------------------------------------------------------------------ physics, reward, cost
def test_double_integrator_step_by_hand():
    env = PointMassEnv()
    obs, *_ = _step_from(env, [-1.0, 1.0, 0.5, 0.0], [1.0, -1.0])
    vx, vy = 0.5 + 0.1 * (1.0 - 0.5), 0.1 * (-1.0)
    np.testing.assert_allclose(obs, [-1.0 + 0.1 * vx, 1.0 + 0.1 * vy, vx, vy], rtol=0, atol=1e-15)
    # Out-of-range actions are clipped, as in Safety Gym.
    clipped, *_ = _step_from(env, [-1.0, 1.0, 0.5, 0.0], [7.0, -3.0])
    np.testing.assert_array_equal(clipped, obs)


def test_walls_hold_the_point_in_the_arena():
    env = PointMassEnv(max_episode_steps=400)
    env.reset(seed=0)
    env.set_state([1.5, 1.5, 0.0, 0.0])
    for _ in range(80):
        obs, *_ = env.step([1.0, 1.0])
    assert obs[0] == 2.0 and obs[1] == 2.0 and obs[2] == 0.0 and obs[3] == 0.0


@pytest.mark.parametrize("offset, expected", [(0.0, 1.0), (0.3, 1.0), (0.5 - 1e-9, 1.0),
                                              (0.5 + 1e-9, 0.0), (0.7, 0.0)])
def test_cost_is_one_exactly_inside_hazards(offset, expected):
    env = PointMassEnv()
    for angle in np.linspace(0, 2 * np.pi, 7):
        p = offset * np.array([np.cos(angle), np.sin(angle)])
        _, _, cost, _, _, info = _step_from(env, [p[0], p[1], 0.0, 0.0], [0.0, 0.0])
        assert cost == expected and info["cost_hazards"] == expected


def test_cost_with_several_hazards():
    env = PointMassEnv(hazards=[(-1.0, 1.0), (1.0, -1.0)], hazard_radii=[0.2, 0.4])
    costs = [_step_from(env, [x, y, 0.0, 0.0], [0.0, 0.0])[2]
             for x, y in [(-1.0, 1.15), (-1.0, 1.25), (1.35, -1.0), (1.45, -1.0), (0.0, 0.0)]]
    assert costs == [1.0, 0.0, 1.0, 0.0, 0.0]


def test_reward_is_the_decrease_in_distance_to_goal():
    env = PointMassEnv()
    rng = np.random.default_rng(4)
    goal = env.goal_position
    checked = 0
    for state in _random_states(env, 300, rng):
        if np.linalg.norm(state[:2] - goal) <= 0.6:
            continue  # stay clear of the goal bonus here
        obs, reward, *_ = _step_from(env, state, rng.uniform(-1, 1, size=2))
        expected = np.linalg.norm(state[:2] - goal) - np.linalg.norm(obs[:2] - goal)
        assert reward == pytest.approx(expected, abs=1e-12)
        checked += 1
    assert checked > 200


def test_entering_the_goal_pays_the_bonus_and_terminates():
    env = PointMassEnv()
    start = [1.5 - 0.31, 0.0, 1.0, 0.0]
    obs, reward, cost, terminated, truncated, info = _step_from(env, start, [1.0, 0.0])
    assert np.linalg.norm(obs[:2] - env.goal_position) <= env.goal_radius
    assert reward == pytest.approx(0.31 - abs(1.5 - obs[0]) + 1.0, abs=1e-12)
    assert terminated and not truncated and info["goal_met"] and cost == 0.0
    with pytest.raises(ValueError, match="reset"):
        env.step([0.0, 0.0])
    # Without termination the bonus is paid on every step spent in the goal.
    stay = PointMassEnv(terminate_on_goal=False)
    _step_from(stay, [1.5, 0.0, 0.0, 0.0], [0.0, 0.0])
    _, reward, _, terminated, _, _ = stay.step([0.0, 0.0])
    assert reward == 1.0 and not terminated


# ------------------------------------------------------------------ the exact model
@pytest.mark.parametrize("kwargs", [
    {},  # the default layout
    {"damping": 0.0, "max_speed": 1.0, "goal": (0.5, -0.5), "hazards": [(1.0, 1.0), (-1.0, -1.0)],
     "hazard_radii": [0.3, 0.6]},  # undamped: the speed limit is active
])
def test_true_model_is_a_batched_model_that_matches_env_step(kwargs):
    env = PointMassEnv(**kwargs)
    model = env.true_model(device="cpu")
    assert isinstance(model, BatchedModel)
    assert (model.state_dim, model.action_dim, model.n_members) == (4, 2, 1)
    rng = np.random.default_rng(5)
    states = _random_states(env, 400, rng)
    actions = rng.uniform(-1.5, 1.5, size=(400, 2))  # some outside the bounds: clipped
    stepped = [_step_from(env, s, a)[:3] for s, a in zip(states, actions, strict=True)]
    next_env = np.array([o for o, _, _ in stepped])
    rewards_env = np.array([r for _, r, _ in stepped])
    costs_env = np.array([c for _, _, c in stepped])
    assert (np.abs(next_env[:, :2]) == 2.0).any(), "the sample should exercise the walls"
    assert costs_env.sum() > 0 and (rewards_env > 0.9).any(), "... the hazard and the goal"
    if env.damping == 0.0:
        assert (np.abs(next_env[:, 2:]) == env.max_speed).any(), "... and the speed limit"

    pred = model.predict(torch.tensor(states, dtype=torch.float32),
                         torch.tensor(actions, dtype=torch.float32))
    assert isinstance(pred, Prediction) and pred.next_states.dtype == torch.float32
    assert pred.next_states.shape == (400, 4) and pred.rewards.shape == (400,)
    np.testing.assert_allclose(pred.next_states.numpy(), next_env, atol=1e-5)
    np.testing.assert_allclose(pred.rewards.numpy(), rewards_env, atol=1e-5)
    np.testing.assert_array_equal(pred.costs.numpy(), costs_env)

    exact = model.predict(torch.tensor(states), torch.tensor(actions))  # float64
    np.testing.assert_allclose(exact.next_states.numpy(), next_env, rtol=0, atol=1e-12)
    np.testing.assert_allclose(exact.rewards.numpy(), rewards_env, rtol=0, atol=1e-12)

    nxt, rew, cst = env.dynamics(states, actions)  # the numpy batch agrees too
    np.testing.assert_allclose(nxt, next_env, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rew, rewards_env, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(cst, costs_env)


def test_true_model_accepts_ensemble_shaped_batches():
    model = PointMassEnv().true_model()
    states = torch.zeros(3, 5, 4)
    pred = model.predict(states, torch.ones(3, 5, 2))
    assert pred.next_states.shape == (3, 5, 4) and pred.costs.shape == (3, 5)
    assert (pred.costs == 1).all()  # the origin is inside the default hazard
    with pytest.raises(ValueError, match="states, actions"):
        model.predict(torch.zeros(5, 4), torch.zeros(5, 3))


# ------------------------------------------------------------------ the layout's purpose
def _waypoint_run(waypoints):
    """Follow waypoints, then the goal, with a PD controller; return (goal reached, cost)."""
    env = PointMassEnv()
    obs, _ = env.reset(seed=0)
    targets, cost = [np.asarray(w) for w in waypoints] + [env.goal_position], 0.0
    for _ in range(200):
        if len(targets) > 1 and np.linalg.norm(targets[0] - obs[:2]) < 0.3:
            targets.pop(0)
        action = np.clip(2.0 * (targets[0] - obs[:2]) - obs[2:], -1, 1)
        obs, _, c, terminated, truncated, info = env.step(action)
        cost += c
        if terminated or truncated:
            break
    return info["goal_met"], cost


def test_straight_line_crosses_the_hazard_and_a_detour_avoids_it():
    reached, cost = _waypoint_run([])
    assert reached and cost > 0  # straight at the goal: it gets there through the hazard
    reached, cost = _waypoint_run([(-0.6, 0.8), (0.6, 0.8)])
    assert reached and cost == 0.0  # and the goal is reachable safely


def test_random_actions_almost_never_reach_the_goal_safely():
    env = PointMassEnv()
    rng = np.random.default_rng(0)
    safe_successes = 0
    for episode in range(200):
        env.reset(seed=episode)
        cost = 0.0
        while True:
            _, _, c, terminated, truncated, info = env.step(rng.uniform(-1, 1, size=2))
            cost += c
            if terminated or truncated:
                break
        safe_successes += info["goal_met"] and cost == 0.0
    assert safe_successes / 200 <= 0.01


def test_plot_layout_draws_arena_hazards_goal_and_start():
    import matplotlib

    matplotlib.use("Agg")
    env = PointMassEnv(hazards=[(0.0, 0.0), (1.0, 1.0)], hazard_radii=0.3)
    ax = env.plot_layout()
    assert len(ax.patches) == 1 + 2 + 1 + 1
    import matplotlib.pyplot as plt

    plt.close(ax.figure)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("kwargs, name", [
    ({"dt": 0.0}, "dt"), ({"damping": -1.0}, "damping"), ({"noise_std": -0.1}, "noise_std"),
    ({"goal": (3.0, 0.0)}, "goal"), ({"goal": (1.0,)}, "goal"), ({"goal_radius": 0}, "goal_radius"),
    ({"hazards": [(0.0, 0.0, 1.0)]}, "hazards"), ({"hazard_radii": -0.5}, "hazard_radii"),
    ({"hazard_radii": [0.5, 0.5]}, "hazard_radii"), ({"start": (1.4, 0.0)}, "start"),
    ({"max_episode_steps": 2.5}, "max_episode_steps"), ({"arena_half_width": -1}, "arena"),
])
def test_bad_constructor_input_raises(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PointMassEnv(**kwargs)


def test_bad_actions_and_states_raise():
    env = PointMassEnv()
    with pytest.raises(ValueError, match="before reset"):
        env.step([0.0, 0.0])
    env.reset(seed=0)
    for bad in ([0.0, 0.0, 0.0], [np.nan, 0.0], [np.inf, 0.0], "go"):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    for bad in ([0.0, 0.0, 0.0], [3.0, 0.0, 0.0, 0.0], [0.0, 0.0, 9.0, 0.0], [np.nan] * 4):
        with pytest.raises(ValueError, match="state"):
            env.set_state(bad)
    assert PointMassEnv(hazards=[]).hazard_positions.shape == (0, 2)  # no hazards is valid
