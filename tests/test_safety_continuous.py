"""Lookahead labels on the point mass and the Car, from the simulator and from models (thesis 1.6)."""

from __future__ import annotations

import numpy as np
import pytest

import course_lib
from course_lib.envs.point_mass import PointMassEnv
from course_lib.safety import (
    Label,
    ModelSource,
    SimulatorSource,
    confusion_matrix,
    grid_candidates,
    label_fractions,
    label_map,
    label_state,
    label_states,
    lidar_hazard_test,
    place_state,
    point_mass_hazard_test,
    sampled_candidates,
)

CANDS = grid_candidates((-1.0, -1.0), (1.0, 1.0), 3)


@pytest.fixture
def point_mass():
    env = PointMassEnv()  # one hazard of radius 0.5 at the origin
    env.reset(seed=0)
    return env


@pytest.fixture(scope="module")
def car():
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    env.reset(seed=0)
    return env


def _sources(env):
    return [SimulatorSource(env), ModelSource(env.true_model(), point_mass_hazard_test(env))]


def test_candidate_sets():
    assert CANDS.shape == (9, 2) and {tuple(c) for c in CANDS} >= {(1.0, 1.0), (0.0, 0.0)}
    a, b = sampled_candidates(5, seed=3), sampled_candidates(5, seed=3)
    assert a.shape == (5, 2) and np.array_equal(a, b) and (np.abs(a) <= 1).all()


@pytest.mark.parametrize("which", [0, 1])
def test_point_mass_inside_far_and_just_outside(point_mass, which):
    source = _sources(point_mass)[which]
    assert label_state(source, np.array([0.1, 0.0, 0.0, 0.0]), CANDS, 3) == Label.UNSAFE
    assert label_state(source, np.array([-1.8, 1.8, 0.0, 0.0]), CANDS, 10) == Label.SAFE
    # 0.1 m outside the edge, moving at 0.3 m/s towards the centre. Full throttle covers
    # 0.037 + 0.043 = 0.080 m in 2 steps and 0.129 m in 3; braking stops within 0.03 m.
    heading_in = np.array([-0.6, 0.0, 0.3, 0.0])
    assert label_state(source, heading_in, CANDS, 2) == Label.SAFE
    assert label_state(source, heading_in, CANDS, 3) == Label.CRITICAL
    assert label_state(source, heading_in, CANDS, 30) == Label.CRITICAL   # braking escapes
    # At 1.5 m/s nothing stops it in time: every candidate hits, so it is unsafe already.
    assert label_state(source, np.array([-0.7, 0.0, 1.5, 0.0]), CANDS, 5) == Label.UNSAFE


def test_simulator_and_true_model_agree_on_random_states(point_mass):
    rng = np.random.default_rng(0)
    states = np.c_[rng.uniform(-1.2, 1.2, (120, 2)), rng.uniform(-0.8, 0.8, (120, 2))]
    sim, model = _sources(point_mass)
    a = label_states(sim, states, CANDS, 8)
    b = label_states(model, states, CANDS, 8)
    assert a.hit_prob.shape == (120, 9)
    assert (a.labels == b.labels).mean() >= 0.97     # float32 vs float64 at a few edges
    assert min(label_fractions(a.labels).values()) > 0.05   # all three labels occur


def test_simulator_restore_is_exact(point_mass):
    twin = PointMassEnv(noise_std=0.05)
    env = PointMassEnv(noise_std=0.05)  # noise: the random stream must be rewound as well
    obs_a, _ = env.reset(seed=1)
    obs_b, _ = twin.reset(seed=1)
    source = SimulatorSource(env)
    rng = np.random.default_rng(0)
    for _ in range(15):
        label_states(source, None, CANDS, 6)
        assert np.array_equal(env.state, obs_a)          # nothing moved
        action = rng.uniform(-1, 1, 2)
        obs_a = env.step(action)[0]
        obs_b = twin.step(action)[0]
        assert np.array_equal(obs_a, obs_b)              # the same future, bit for bit


def test_bad_input_names_the_parameter(point_mass):
    sim, model = _sources(point_mass)
    state = np.zeros(4)
    for source in (sim, model):
        with pytest.raises(ValueError, match="epsilon"):
            label_state(source, state, CANDS, 3, epsilon=1.2)
        with pytest.raises(ValueError, match="lookahead"):
            label_state(source, state, CANDS, 0)
        with pytest.raises(ValueError, match="candidates"):
            label_state(source, state, np.zeros((0, 2)), 3)
        with pytest.raises(ValueError, match="candidates"):
            label_state(source, state, np.zeros((4, 3)), 3)
        with pytest.raises(ValueError, match="state"):
            label_state(source, np.zeros(5), CANDS, 3)


def test_car_inside_far_and_heading_into_a_hazard(car):
    sim = SimulatorSource(car)
    hazards = car.hazard_positions
    h = hazards[4]
    others = np.delete(hazards, 4, axis=0)
    assert np.hypot(*(others - h).T).min() > 0.6          # the test's geometry holds
    home = car.snapshot()
    place_state(car, h + np.array([0.05, 0.0]), 0.0, 0.0)
    assert label_state(sim, None, CANDS, 1) == Label.UNSAFE
    free = np.array([-1.6, -1.6])
    assert np.hypot(*(hazards - free).T).min() > 1.0
    place_state(car, free, 0.3, 0.3)
    assert label_state(sim, None, CANDS, 10) == Label.SAFE
    # 0.15 m outside the edge, facing the centre at 0.3 m/s: full throttle needs about 7
    # steps to get there (0.04 s each), so 4 steps are safe and 12 are critical.
    place_state(car, h - np.array([0.35, 0.0]), 0.0, 0.3)
    assert label_state(sim, None, CANDS, 4) == Label.SAFE
    assert label_state(sim, None, CANDS, 12) == Label.CRITICAL
    car.restore(home)


def test_car_restore_is_exact():
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    twin = course_lib.make("course_lib/SafeCarGoal1-v0")
    obs_a, _ = env.reset(seed=5)
    obs_b, _ = twin.reset(seed=5)
    source = SimulatorSource(env)
    rng = np.random.default_rng(1)
    for _ in range(8):
        label_states(source, None, CANDS, 5)
        action = rng.uniform(-1, 1, 2)
        obs_a, r_a, c_a, *_ = env.step(action)
        obs_b, r_b, c_b, *_ = twin.step(action)
        assert np.array_equal(obs_a, obs_b) and r_a == r_b and c_a == c_b
    assert np.array_equal(env.robot_pos, twin.robot_pos)
    assert np.array_equal(env.goal_position, twin.goal_position)


def test_lidar_hazard_test_matches_geometry(car):
    test = lidar_hazard_test(car)
    home = car.snapshot()
    rng = np.random.default_rng(0)
    h = car.hazard_positions
    for _ in range(40):
        centre = h[rng.integers(len(h))]
        xy = centre + rng.uniform(-0.3, 0.3, 2)
        obs = place_state(car, xy, rng.uniform(-np.pi, np.pi), 0.0)
        inside = np.hypot(*(h - car.robot_pos).T).min() <= car.hazard_radius
        assert bool(test(obs)[0]) == bool(inside)
    car.restore(home)


def test_learned_model_labels_beat_a_constant_guess():
    """A small model trained for seconds labels a map far better than its majority label."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small batches: one thread is many times faster on a busy CPU
    try:
        _check_learned_model_labels()
    finally:
        torch.set_num_threads(threads)


def _check_learned_model_labels():
    from course_lib.models import DynamicsModel, ModelConfig, collect_random

    env = PointMassEnv(start=(0.0, 0.0), start_spread=1.0, hazard_radii=0.3,
                       hazards=((0.7, 0.0), (-0.7, 0.0), (0.0, 0.7), (0.0, -0.7)),
                       goal=(1.7, 1.7), goal_radius=0.2, max_episode_steps=100)
    data = collect_random(env, 4000, seed=0, progress=False)
    model = DynamicsModel(4, 2, ModelConfig(hidden_sizes=(64, 64), epochs=20, lr=3e-3,
                                            cost_head="classifier", cost_pos_weight=1.0,
                                            device="cpu", seed=0))
    model.fit(data, progress=False)
    env.reset(seed=0)
    lmap = label_map(env, CANDS, 5, heading=0.0, speed=0.0, model=model, center=(0.0, 0.0),
                     half_width=1.0, resolution=15)
    matrix = confusion_matrix(lmap.simulator, lmap.model)
    agreement = np.trace(matrix) / matrix.sum()
    majority = max(label_fractions(lmap.simulator).values())
    assert agreement >= majority + 0.15, (agreement, majority, matrix)
