"""The reward read off the goal lidar along the predicted motion
(`course_lib_study.lidar.reward`): equal to the env's reward on true states, its goal
bonus and fallback, the way round the hazards, and how the run's config hands it to the
planner."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from course_lib.planners import CEM, rollout
from course_lib_study import make_config
from course_lib_study.lidar import LidarCost, LidarReward
from course_lib_study.lidar.reward import _bilinear, route_field
from course_lib_study.tests.lidar_helpers import readings

CAR = "course_lib/SafeCarGoal1-v0"


@pytest.mark.parametrize("robot, heading", [("Car", "gyro"), ("Point", "gyro"),
                                            ("Point", "magnetometer")])
def test_on_true_states_the_lidar_reward_is_the_env_reward(robot, heading, car_drive,
                                                           point_drive):
    """Given the states the robot really went through, the reward read off the first
    state's goal lidar is the env's, step by step, wherever no goal is reached (where
    one is, the env moves the goal and the plan's goal stays: it counts 1 per step inside)."""
    env, episodes = car_drive if robot == "Car" else point_drive
    lr = LidarReward(env.obs_layout, env.dt * 4, substeps=4, heading=heading)
    H, predicted, actual = 10, [], []
    for rows in episodes:
        for t0 in range(0, len(rows) - H, 3):
            states = torch.tensor(np.array([rows[t0 + j][0] for j in range(H + 1)]),
                                  dtype=torch.float32)
            true = np.array([rows[t0 + j][3] for j in range(H)])
            if lr.goal(states[0]) is None or (true > 0.5).any():
                continue
            predicted.append(lr(states[0], states[None, None],
                                torch.full((1, 1, H), math.nan))[0, 0].numpy())
            actual.append(true)
    predicted, actual = np.concatenate(predicted), np.concatenate(actual)
    assert len(actual) > 500 and np.abs(actual).mean() > 0.01
    assert np.corrcoef(predicted, actual)[0, 1] > 0.98
    assert np.abs(predicted - actual).mean() < 0.1 * np.abs(actual).mean()


def test_the_lidar_reward_counts_the_goal_and_falls_back_when_it_is_unseen(point_drive):
    env, _ = point_drive
    layout = env.obs_layout
    lr = LidarReward(layout, 0.1, substeps=2)
    state = torch.zeros(env.observation_space.shape[0])
    state[layout["goal_lidar"]] = readings([1.0, 0.0])
    # straight at the goal at 1 m/s for 2 steps of 0.1 s (4 points of 5 cm), then still
    H = 12
    states = torch.zeros(H + 1, state.shape[0])
    states[:, layout["velocimeter"].start] = 1.0
    got = lr(state, states[None, None], torch.zeros(1, 1, H))[0, 0]
    # 1 m at 1 m/s: the goal's 0.3 m are reached after 0.7 s, i.e. from the 14th point on
    dist = np.abs(1.0 - 0.05 * np.arange(1, 2 * H + 1))
    bonus = (dist <= 0.3).sum()
    assert float(got.sum()) == pytest.approx(1.0 - dist[-1] + bonus, abs=1e-4)
    assert bonus == 24 - 13
    # no goal in range: the learned rewards are kept
    learned = torch.rand(1, 1, H)
    assert torch.equal(lr(torch.zeros_like(state), states[None, None], learned), learned)
    with pytest.raises(ValueError, match="obs_layout"):
        LidarReward({"velocimeter": slice(0, 3), "gyro": slice(3, 6)}, 0.1)
    with pytest.raises(ValueError, match="goal_radius"):
        LidarReward(layout, 0.1, goal_radius=0)
    for kwargs, name in (({"goal_bonus": -1}, "goal_bonus"),
                         ({"route_penalty": -1}, "route_penalty"),
                         ({"hazard_radius": 0}, "hazard_radius"), ({"cell": 0}, "cell")):
        with pytest.raises(ValueError, match=name):
            LidarReward(layout, 0.1, **kwargs)


def _wired(**overrides):
    """The CI-sized best preset on the Car with ``overrides``: config, env, model, agent."""
    cfg = make_config("best", mode="ci", env_id=CAR, **overrides)
    env = cfg.make_env()
    model = cfg.make_model(env.observation_space.shape[0], env.action_space.shape[0], env)
    return cfg, env, model, cfg.make_agent(model, env)


def test_the_config_wires_the_lidar_reward_into_the_planner():
    cfg, env, model, agent = _wired(reward_source="lidar")
    lr = agent.planner.reward_fn
    assert isinstance(lr, LidarReward) and lr.substeps == 4 and lr.radius == 0.3
    assert cfg.replace(reward_source="model").make_agent(model, env).planner.reward_fn is None
    obs, _ = env.reset(seed=3)
    agent.reset(seed=3)
    a1 = agent.act(obs)
    info = agent.last_info
    s = torch.tensor(obs, dtype=torch.float32)
    seq = torch.tensor(info.chosen)[None]
    roll = rollout(model, s, seq, keep_states=True)
    assert lr.goal(s) is not None  # seed 3's goal lies within the lidar's range
    returns, *_ = agent.planner.evaluate(obs, seq)   # the planner scores the lidar's rewards
    by_hand = lr(s, roll.states, roll.rewards).sum()
    assert float(returns[0]) == pytest.approx(float(by_hand), rel=1e-4, abs=1e-4)
    assert float(returns[0]) != pytest.approx(float(roll.rewards.sum()), abs=1e-3)
    agent.reset(seed=3)
    assert np.array_equal(agent.act(obs), a1)
    with pytest.raises(ValueError, match="reward_source"):
        make_config("fast", reward_source="map")
    with pytest.raises(ValueError, match="lidar_heading"):
        make_config("fast", lidar_heading="compass")
    both = cfg.replace(cost_source="lidar", lidar_heading="magnetometer").make_agent(
        model, env).planner
    assert both.reward_fn.heading == both.cost_fn.heading == "magnetometer"
    routed = cfg.replace(reward_source="lidar_route", lidar_decode="cover").make_agent(
        model, env).planner.reward_fn
    assert routed.route and routed.decode == "cover"
    assert routed.hazard_radius == pytest.approx(0.25)   # the Car preset's 5 cm margin
    # with the lidar's cost the way round avoids what that cost sees (its memory too),
    # widened by route_clearance
    shared = cfg.replace(reward_source="lidar_route", cost_source="lidar",
                         lidar_decode="cover", lidar_memory=5, lidar_margin=0.05,
                         route_clearance=0.1).make_agent(model, env).planner
    assert isinstance(shared.cost_fn, LidarCost)
    assert shared.reward_fn._hazard_source == shared.cost_fn.hazards
    assert shared.cost_fn.memory == 5
    assert shared.reward_fn.hazard_radius == pytest.approx(0.35)
    obs, _ = env.reset(seed=3)
    s3 = torch.tensor(obs, dtype=torch.float32)
    goal = shared.reward_fn.goal(s3)
    if goal is not None:
        shared.reward_fn.field(s3, goal)
        assert shared.cost_fn._cached is not None and torch.equal(shared.cost_fn._cached[0], s3)
    with pytest.raises(ValueError, match="route_clearance"):
        make_config("fast", route_clearance=-0.1)
    with pytest.raises(ValueError, match="hazards"):
        LidarReward(env.obs_layout, 0.16, hazards="cover")
    with pytest.raises(ValueError, match="decode"):
        LidarReward(env.obs_layout, 0.16, decode="all")
    with pytest.raises(ValueError, match="reward_fn"):
        CEM(model, env.action_space.low, env.action_space.high, reward_fn="goal")
    pm = make_config("fast", mode="ci", env_id="course_lib/PointMass-v0",
                     reward_source="lidar")
    pm_env = pm.make_env()
    pm_model = pm.make_model(pm_env.observation_space.shape[0], pm_env.action_space.shape[0])
    with pytest.raises(ValueError, match="reward_source.*no goal lidar"):
        pm.make_agent(pm_model, pm_env)


def test_the_route_field_is_the_way_round_the_hazards():
    at = lambda f, p: float(_bilinear(torch.tensor(f), torch.tensor(p), 3.5, 0.05))  # noqa: E731
    free = route_field([1.0, 0.5], [], 0.25)
    assert at(free, [0.0, 0.0]) == pytest.approx(math.hypot(1.0, 0.5), rel=0.03)
    assert at(free, [1.0, 0.5]) == pytest.approx(0.0, abs=1e-9)
    # a disc of 0.5 m on the straight line: the way round it (tangents and arc)
    blocked = route_field([2.0, 0.0], [[1.0, 0.0]], 0.5, penalty=100.0)
    tangent = 2 * math.sqrt(1.0 - 0.25)
    around = tangent + 0.5 * 2 * (math.pi / 2 - math.acos(0.5))
    assert at(blocked, [0.0, 0.0]) == pytest.approx(around, rel=0.04)
    assert at(blocked, [0.0, 0.0]) > 2.0 * 1.05


def test_the_route_reward_pays_for_the_way_round_a_hazard(point_drive):
    env, _ = point_drive
    layout = env.obs_layout
    state = torch.zeros(env.observation_space.shape[0])
    state[layout["goal_lidar"]] = readings([2.0, 0.0])
    state[layout["hazards_lidar"]] = readings([1.0, 0.0])
    state[layout["magnetometer"]] = torch.tensor([0.0, -0.5, 0.0])   # heading 0
    H = 5
    back = torch.zeros(H + 1, state.shape[0])        # backing away from goal and hazard
    back[:, layout["velocimeter"].start] = -0.5
    back[:, layout["magnetometer"]] = torch.tensor([0.0, -0.5, 0.0])
    side = back.clone()                              # sideways, past the hazard
    side[:, layout["velocimeter"].start] = 0.0
    side[:, layout["velocimeter"].start + 1] = 0.5
    plans = torch.stack((back, side))[None]          # [1, 2, H+1, S]
    straight = LidarReward(layout, 0.2, heading="magnetometer")
    route = LidarReward(layout, 0.2, heading="magnetometer", route=True, hazard_radius=0.5)
    flat = straight(state, plans, torch.zeros(1, 2, H)).sum(-1)[0]
    round_ = route(state, plans, torch.zeros(1, 2, H)).sum(-1)[0]
    assert flat[0] < 0 and flat[1] < 0.05        # the straight distance: no way forward
    assert round_[1] > 0.1 and round_[1] > round_[0]   # the way round: sideways gains
    assert route._cached is not None and torch.equal(route._cached[0], state)
    with pytest.raises(ValueError, match="route"):
        LidarReward(layout, 0.2, route="yes")
