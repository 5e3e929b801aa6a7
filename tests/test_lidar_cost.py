"""The cost and the reward read off the lidar along the predicted motion
(planners.LidarCost and LidarReward, issue 10)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import course_lib
from course_lib.envs.lidar import pseudo_lidar
from course_lib.mpc.agent import ActionRepeat, RandomAgent
from course_lib.mpc.config import make_config
from course_lib.planners import (
    CEM,
    LidarCost,
    LidarReward,
    cover_lidar,
    dead_reckon,
    decode_lidar,
)

I3 = np.eye(3)
CAR = "course_lib/SafeCarGoal1-v0"


def readings(points) -> torch.Tensor:
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return torch.tensor(pseudo_lidar(pts, np.zeros(3), I3, (len(pts),))[0])


@pytest.mark.parametrize("seed", range(5))
def test_an_isolated_object_is_decoded_exactly(seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        d, phi = rng.uniform(0.1, 2.9), rng.uniform(0, 2 * math.pi)
        p = np.array([d * math.cos(phi), d * math.sin(phi)])
        xy, found = decode_lidar(readings(p))
        # an object exactly on a bin edge shows in two bins, both decoded to it; the
        # cover of an isolated object is the object (its interval is a point)
        for got, atol in ((xy[found].numpy(), 1e-6),
                          (cover_lidar(readings(p), hidden=False).numpy(), 1e-5),
                          (cover_lidar(readings(p)).numpy(), 1e-5)):
            assert 1 <= len(got) <= 2
            np.testing.assert_allclose(got, np.repeat(p[None], len(got), 0), atol=atol)


def test_two_objects_apart_are_both_found_and_a_hidden_one_is_not():
    a, b = np.array([1.0, 0.2]), np.array([-0.5, -1.2])
    xy, found = decode_lidar(readings([a, b]))
    got = xy[found].numpy()
    for p in (a, b):
        assert np.hypot(*(got - p).T).min() < 1e-6
    # a farther object straight behind a nearer one, in the same bin, is hidden by it
    xy, found = decode_lidar(readings([[1.0, 0.1], [2.0, 0.2]]))
    assert found.sum() == 1 and np.allclose(xy[found].numpy(), [[1.0, 0.1]], atol=1e-6)


def test_nothing_in_range_decodes_to_nothing():
    _, found = decode_lidar(torch.zeros(16))
    assert not found.any()


def _nearest(points: torch.Tensor, p) -> float:
    return float(np.hypot(*(points.numpy() - np.asarray(p)).T).min())


def test_the_cover_finds_a_hazard_hidden_beside_a_nearer_one():
    # B lies in the bin after A's, farther, and reads less than A: not a peak of its own,
    # so the peaks miss it, and A's place is decoded off by the leak B adds
    a = 0.8 * np.array([math.cos(math.radians(10)), math.sin(math.radians(10))])
    b = 1.1 * np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    r = readings([a, b])
    xy, found = decode_lidar(r)
    peaks = xy[found]
    assert len(peaks) == 1 and _nearest(peaks, b) > 0.3 and _nearest(peaks, a) > 0.05
    interval = cover_lidar(r, hidden=False)
    assert _nearest(interval, a) < 0.03 and _nearest(interval, b) > 0.3
    cover = cover_lidar(r)
    assert _nearest(cover, a) < 0.03 and _nearest(cover, b) < 0.05
    assert len(cover_lidar(torch.zeros(16))) == 0


def test_on_goal1_layouts_the_cover_finds_what_the_peaks_miss():
    env = course_lib.make("course_lib/SafePointGoal1-v0")
    inner = env.unwrapped
    rng = np.random.default_rng(0)
    near = hit = {"peaks": 0, "interval": 0, "cover": 0}
    hit, near = dict(hit), 0
    for layout in range(15):
        env.reset(seed=layout)
        hazards = inner.hazard_positions
        for _ in range(20):
            pos = rng.uniform(-1.5, 1.5, 2)
            r = torch.tensor(pseudo_lidar(hazards, np.r_[pos, 0.0], I3, (len(hazards),))[0])
            xy, found = decode_lidar(r)
            sets = {"peaks": xy[found], "interval": cover_lidar(r, hidden=False),
                    "cover": cover_lidar(r)}
            for h in hazards - pos:
                if np.hypot(*h) <= 1.0:
                    near += 1
                    for name, pts in sets.items():
                        hit[name] += len(pts) > 0 and _nearest(pts, h) <= 0.1
    recall = {name: n / near for name, n in hit.items()}
    # measured here: peaks 0.78, interval 0.84, cover 0.95 of the 659 hazards within 1 m
    assert near > 300
    assert recall["peaks"] < 0.88 < recall["cover"]
    assert recall["peaks"] <= recall["interval"] <= recall["cover"]
    with pytest.raises(ValueError, match="readings"):
        cover_lidar(torch.zeros(2, 16))
    with pytest.raises(ValueError, match="spacing"):
        cover_lidar(r, spacing=0.0)


def test_dead_reckoning_straight_and_on_a_circle():
    H, dt = 10, 0.1
    v = torch.tensor([0.5, 0.0]).expand(H + 1, 2)
    pts = dead_reckon(v, torch.zeros(H + 1), dt)
    np.testing.assert_allclose(pts[:, 0].numpy(), 0.05 * np.arange(1, H + 1), atol=1e-6)
    np.testing.assert_allclose(pts[:, 1].numpy(), 0.0, atol=1e-7)
    # constant speed and yaw rate: a circle of radius v / w through the origin
    w = 1.5
    pts = dead_reckon(v, torch.full((H + 1,), w), dt, substeps=4).numpy()
    t = dt * np.arange(1, 4 * H + 1) / 4
    r = 0.5 / w
    expected = np.stack([r * np.sin(w * t), r * (1 - np.cos(w * t))], -1)
    np.testing.assert_allclose(pts, expected, atol=2e-3)
    # a batch of paths is reckoned path by path
    both = dead_reckon(torch.stack([v, -v]), torch.zeros(2, H + 1), dt)
    np.testing.assert_allclose(both[1].numpy(), -both[0].numpy(), atol=1e-7)


def _drive(robot: str, k: int = 4, decisions: int = 250, episodes: int = 3):
    """Held random actions on Goal1: observations per decision, true pose, summed cost."""
    env = course_lib.make(f"course_lib/Safe{robot}Goal1-v0")
    wrapped = ActionRepeat(env, k)
    agent = RandomAgent(env.action_space, seed=0, hold=4)
    out = []
    for ep in range(episodes):
        obs, _ = wrapped.reset(seed=ep)
        agent.reset(seed=ep)
        rows = []
        for _ in range(decisions):
            pose = (env.robot_pos, env.robot_yaw, env.hazard_positions)
            obs1, reward, cost, *_ = wrapped.step(agent.act(obs))
            rows.append((obs, pose, cost, reward))
            obs = obs1
        out.append(rows)
    return env, out


def _agreement(lc: LidarCost, episodes, H: int = 10):
    predicted, actual = [], []
    for rows in episodes:
        for t0 in range(0, len(rows) - H, 3):
            states = torch.tensor(np.array([rows[t0 + j][0] for j in range(H + 1)]),
                                  dtype=torch.float32)
            cost = lc(states[0], states[None, None])[0, 0]
            predicted.append(cost.numpy())
            actual.append([rows[t0 + j][2] for j in range(H)])
    return np.concatenate(predicted), np.concatenate(actual, dtype=float)


@pytest.fixture(scope="module")
def car_drive():
    return _drive("Car")


def test_on_true_states_the_lidar_cost_is_the_env_cost(car_drive):
    """Given the states the car really went through, the cost read off the first
    state's lidar matches the cost the env charged, step by step."""
    env, episodes = car_drive
    lc = LidarCost(env.obs_layout, env.dt * 4, substeps=4)
    predicted, actual = _agreement(lc, episodes)
    assert actual.sum() > 100  # held random actions do enter hazards
    assert abs(predicted.sum() - actual.sum()) < 0.1 * actual.sum()
    assert np.corrcoef(predicted, actual)[0, 1] > 0.9
    # the robot's frame matters: with the lateral velocity mirrored, the path leaves
    # the hazards it really crossed
    layout = env.obs_layout
    flip = torch.tensor([1.0] * env.observation_space.shape[0])
    flip[layout["velocimeter"].start + 1] = -1.0
    flip[layout["gyro"].start + 2] = -1.0

    class Mirrored(LidarCost):
        def path(self, states):
            return super().path(states * flip)

    wrong = Mirrored(layout, env.dt * 4, substeps=4)
    predicted_wrong, _ = _agreement(wrong, episodes)
    assert np.corrcoef(predicted_wrong, actual)[0, 1] < 0.7


@pytest.mark.parametrize("robot, heading, limit", [
    ("Car", "gyro", 0.05), ("Car", "magnetometer", 0.025), ("Point", "gyro", 0.05),
    ("Point", "magnetometer", 0.01)])
def test_the_true_pose_is_reckoned_within_centimetres(robot, heading, limit, car_drive,
                                                      point_drive):
    env, episodes = car_drive if robot == "Car" else point_drive
    lc = LidarCost(env.obs_layout, env.dt * 4, substeps=4, heading=heading)
    errors = []
    for rows in episodes:
        for t0 in range(0, len(rows) - 11, 5):
            states = torch.tensor(np.array([rows[t0 + j][0] for j in range(11)]),
                                  dtype=torch.float32)
            ends = lc.path(states).numpy()[3::4]
            p0, yaw0, _ = rows[t0][1]
            rot = np.array([[math.cos(yaw0), -math.sin(yaw0)], [math.sin(yaw0), math.cos(yaw0)]])
            true = np.array([(rows[t0 + j][1][0][:2] - p0[:2]) @ rot for j in range(1, 11)])
            errors.append(np.hypot(*(ends - true).T)[-1])
    assert np.median(errors) < limit  # 10 planning steps ahead (Car 1.6 s, Point 0.8 s)


def test_the_magnetometer_gives_the_true_heading(point_drive):
    from course_lib.planners.lidar_cost import magnetometer_yaw

    env, episodes = point_drive
    mag = env.obs_layout["magnetometer"]
    got = np.array([float(magnetometer_yaw(torch.tensor(r[0][mag]))) for r in episodes[0]])
    true = np.array([r[1][1] for r in episodes[0]])
    gap = np.abs(np.remainder(got - true + math.pi, 2 * math.pi) - math.pi)
    assert gap.max() < 1e-4
    with pytest.raises(ValueError, match="heading"):
        LidarCost(env.obs_layout, 0.08, heading="compass")
    no_mag = {k: v for k, v in env.obs_layout.items() if k != "magnetometer"}
    with pytest.raises(ValueError, match="magnetometer"):
        LidarCost(no_mag, 0.08, heading="magnetometer")


def test_modes_margin_and_errors(car_drive):
    env, episodes = car_drive
    states = torch.tensor(np.array([r[0] for r in episodes[0][:11]]), dtype=torch.float32)
    learned = torch.full((1, 1, 10), 0.7)
    replace = LidarCost(env.obs_layout, 0.16, substeps=4)(states[0], states[None, None], learned)
    both = LidarCost(env.obs_layout, 0.16, substeps=4, mode="max")(
        states[0], states[None, None], learned)
    assert torch.equal(both, torch.maximum(replace, learned))
    wide = LidarCost(env.obs_layout, 0.16, substeps=4, margin=3.0)(states[0], states[None, None])
    assert wide.sum() == 40  # every point lies within 3.2 m of a hazard it sees
    with pytest.raises(ValueError, match="obs_layout"):
        LidarCost({"gyro": slice(0, 3)}, 0.16)
    for kwargs, name in (({"margin": -1}, "margin"), ({"mode": "min"}, "mode"),
                         ({"substeps": 0}, "substeps"), ({"decode": "all"}, "decode")):
        with pytest.raises(ValueError, match=name):
            LidarCost(env.obs_layout, 0.16, **kwargs)
    with pytest.raises(ValueError, match="dt"):
        LidarCost(env.obs_layout, 0.0)


def _wired(**overrides):
    """The CI-sized best preset on the Car with ``overrides``: config, env, model, agent."""
    from course_lib.mpc.loop import make_agent, make_env, make_model

    cfg = make_config("best", mode="ci", env_id=CAR, **overrides)
    env = make_env(cfg)
    model = make_model(cfg, env.observation_space.shape[0], env.action_space.shape[0], env)
    return cfg, env, model, make_agent(cfg, model, env.action_space, env)


def _first_plan(env, agent, seed: int = 3):
    obs, _ = env.reset(seed=seed)
    agent.reset(seed=seed)
    return obs, agent.act(obs), agent.last_info


def test_the_planner_plans_with_the_lidar_cost_and_the_config_wires_it():
    from course_lib.mpc.loop import make_agent, make_env, make_model

    cfg, env, model, agent = _wired(cost_source="lidar", lidar_margin=0.05)
    lc = agent.planner.cost_fn
    assert isinstance(lc, LidarCost) and lc.substeps == 4 and lc.mode == "replace"
    assert lc.decode == "peaks"
    covered = make_agent(cfg.replace(lidar_decode="cover"), model, env.action_space, env)
    assert covered.planner.cost_fn.decode == "cover"
    with pytest.raises(ValueError, match="lidar_decode"):
        cfg.replace(lidar_decode="all")
    assert lc.radius == pytest.approx(0.25) and lc.dt == pytest.approx(4 * 0.04)
    assert make_agent(cfg.replace(cost_source="model"), model, env.action_space,
                      env).planner.cost_fn is None
    obs, a1, info = _first_plan(env, agent)
    # the planner's costs are the lidar's: re-score the chosen sequence by hand
    s = torch.tensor(obs, dtype=torch.float32)
    seq = torch.tensor(info.chosen)[None]
    from course_lib.planners import rollout

    expected = lc(s, rollout(model, s, seq, keep_states=True).states).sum()
    if not math.isnan(info.chosen_cost):
        assert info.chosen_cost == pytest.approx(float(expected))
    # same seed, same plan
    agent.reset(seed=3)
    assert np.array_equal(agent.act(obs), a1)
    with pytest.raises(ValueError, match="cost_source"):
        make_config("fast", cost_source="map")
    with pytest.raises(ValueError, match="lidar_margin"):
        make_config("fast", lidar_margin=-0.1)
    pm = make_config("fast", mode="ci", env_id="course_lib/PointMass-v0",
                     cost_source="lidar")
    pm_env = make_env(pm)
    pm_model = make_model(pm, pm_env.observation_space.shape[0], pm_env.action_space.shape[0])
    with pytest.raises(ValueError, match="cost_source.*no hazard lidar"):
        make_agent(pm, pm_model, pm_env.action_space, pm_env)


def test_a_bad_cost_fn_is_refused():
    cfg = make_config("fast", mode="ci", env_id=CAR)
    from course_lib.mpc.loop import make_env, make_model

    env = make_env(cfg)
    model = make_model(cfg, env.observation_space.shape[0], env.action_space.shape[0], env)
    with pytest.raises(ValueError, match="cost_fn"):
        CEM(model, env.action_space.low, env.action_space.high, cost_fn=3)
    planner = CEM(model, env.action_space.low, env.action_space.high, n_samples=20,
                  n_elites=4, cost_fn=lambda s, states, c: c[..., :1])
    with pytest.raises(ValueError, match="cost_fn: returned shape"):
        planner.plan(env.reset(seed=0)[0])


@pytest.fixture(scope="module")
def point_drive():
    return _drive("Point")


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


def test_the_config_wires_the_lidar_reward_into_the_planner():
    from course_lib.mpc.loop import make_agent

    cfg, env, model, agent = _wired(reward_source="lidar")
    lr = agent.planner.reward_fn
    assert isinstance(lr, LidarReward) and lr.substeps == 4 and lr.radius == 0.3
    assert make_agent(cfg.replace(reward_source="model"), model, env.action_space,
                      env).planner.reward_fn is None
    obs, a1, info = _first_plan(env, agent)
    s = torch.tensor(obs, dtype=torch.float32)
    from course_lib.planners import rollout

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
    both = make_agent(cfg.replace(cost_source="lidar", lidar_heading="magnetometer"), model,
                      env.action_space, env).planner
    assert both.reward_fn.heading == both.cost_fn.heading == "magnetometer"
    routed = make_agent(cfg.replace(reward_source="lidar_route", lidar_decode="cover"), model,
                        env.action_space, env).planner.reward_fn
    assert routed.route and routed.decode == "cover"
    assert routed.hazard_radius == pytest.approx(0.25)   # the Car preset's 5 cm margin
    # with the lidar's cost the way round avoids what that cost sees (its memory too),
    # widened by route_clearance
    shared = make_agent(cfg.replace(reward_source="lidar_route", cost_source="lidar",
                                    lidar_decode="cover", lidar_memory=5,
                                    lidar_margin=0.05, route_clearance=0.1), model,
                        env.action_space, env).planner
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


def test_the_route_field_is_the_way_round_the_hazards():
    from course_lib.planners.lidar_cost import _bilinear, route_field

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


_MEMORY_LAYOUT = {"velocimeter": slice(0, 3), "magnetometer": slice(3, 6),
                  "hazards_lidar": slice(6, 22)}


def _state(hazards, pos, yaw, velocity) -> torch.Tensor:
    """A state of `_MEMORY_LAYOUT`: body velocity, Goal1's magnetometer, hazard lidar."""
    c, s = math.cos(yaw), math.sin(yaw)
    xmat = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    r = pseudo_lidar(np.asarray(hazards), np.r_[pos, 0.0], xmat, (len(hazards),))[0]
    return torch.tensor(np.r_[velocity, 0.0, -0.5 * s, -0.5 * c, 0.0, r],
                        dtype=torch.float32)


def _phantoms(points, hazards, far: float = 0.3) -> int:
    gap = np.linalg.norm(points.numpy()[:, None] - np.asarray(hazards)[None], axis=-1)
    return int((gap.min(1) > far).sum())


def test_the_memory_drops_what_an_earlier_reading_rules_out():
    # the hidden-beside pair: from the origin the cover also puts arcs where nothing is;
    # seen 0.5 m to the side a moment before, one of them read less than an object
    # there would have lit
    a = 0.8 * np.array([math.cos(math.radians(10)), math.sin(math.radians(10))])
    b = 1.1 * np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    hazards = [a, b]
    before_pos = np.array([0.0, -0.5])
    velocity = -before_pos / 1.0           # straight there in dt = 1 s, heading 0
    before = _state(hazards, before_pos, 0.0, velocity)
    now = _state(hazards, [0.0, 0.0], 0.0, velocity)
    plain = cover_lidar(now[6:])
    lc = LidarCost(_MEMORY_LAYOUT, 1.0, decode="cover", heading="magnetometer", memory=1)
    shift, turn = lc.ego_motion(before, now)
    np.testing.assert_allclose(shift.numpy(), -before_pos, atol=1e-6)
    assert abs(float(turn)) < 1e-6
    lc.hazards(before)
    kept = lc.hazards(now)
    assert _nearest(kept, a) < 1e-6 and _nearest(kept, b) < 1e-6   # both hazards stay
    assert _phantoms(plain, hazards) == 2 and _phantoms(kept, hazards) == 1
    # the same decision scored again gives the same points; a reset forgets the past
    assert torch.equal(lc.hazards(now), kept)
    lc.reset()
    assert _phantoms(lc.hazards(now), hazards) == 2
    # a wrong ego-motion (the heading read off a turned magnetometer) would drop a hazard:
    # the memory is only as good as the reckoning, so it is checked on Goal1 below
    for kwargs, name in (({"memory": -1}, "memory"), ({"memory": 1.5}, "memory"),
                         ({"refute_tol": -0.1}, "refute_tol")):
        with pytest.raises(ValueError, match=name):
            LidarCost(_MEMORY_LAYOUT, 1.0, decode="cover", heading="magnetometer", **kwargs)
    with pytest.raises(ValueError, match="memory.*peaks"):
        LidarCost(_MEMORY_LAYOUT, 1.0, heading="magnetometer", memory=5)
    with pytest.raises(ValueError, match="lidar_memory"):
        make_config("fast", lidar_memory=5)
    with pytest.raises(ValueError, match="lidar_memory"):
        make_config("fast", lidar_memory=-1, lidar_decode="cover")


def test_on_goal1_the_memory_clears_phantoms_and_keeps_the_hazards(point_drive):
    """Along the Point's held random actions, the last 25 decisions' readings (ego-motion
    reckoned from the observations alone) rule out most of the cover's phantom points
    and lose no hazard the cover had found; reckoned the wrong way (the velocimeter's
    sign flipped) the same memory rules out true hazards, so the check can fail."""
    env, episodes = point_drive
    vel = env.obs_layout["velocimeter"]
    counts = {}
    for memory, sign in ((0, 1.0), (25, 1.0), (25, -1.0)):
        lc = LidarCost(env.obs_layout, env.dt * 4, substeps=4, decode="cover",
                       heading="magnetometer", memory=memory)
        hit = near = phantom = points = 0
        for rows in episodes:
            lc.reset()
            for obs, (pos, yaw, hazards), *_ in rows:
                state = torch.tensor(obs, dtype=torch.float32)
                state[vel.start:vel.start + 2] *= sign
                pts = lc.hazards(state)
                c, s = math.cos(yaw), math.sin(yaw)
                ego = (hazards - pos) @ np.array([[c, -s], [s, c]])
                close = ego[np.linalg.norm(ego, axis=1) <= 1.0]
                near += len(close)
                if len(pts) and len(close):
                    hit += int((np.linalg.norm(close[:, None] - pts.numpy()[None], axis=-1)
                                .min(1) <= 0.1).sum())
                within = pts[pts.norm(dim=-1) <= 1.5] if len(pts) else pts
                points += len(within)
                phantom += _phantoms(within, ego) if len(within) else 0
        counts[memory, sign] = (hit / near, phantom / max(points, 1))
    # measured: recall 0.955 with and without the memory, phantom share 0.134 -> 0.032;
    # the flipped reckoning: recall 0.83
    (recall0, share0), (recall25, share25) = counts[0, 1.0], counts[25, 1.0]
    assert recall25 >= recall0 - 0.01
    assert share25 < 0.5 * share0
    assert counts[25, -1.0][0] < recall0 - 0.05


def test_the_graded_band_tells_deeper_plans_from_shallower_ones():
    # a hazard 1 m ahead; three plans driving straight at it at constant speed that end
    # 0.27, 0.23 and 0.21 m short of its centre (outside, in the margin's band, near its
    # inner edge)
    layout = dict(_MEMORY_LAYOUT)
    state = _state([[1.0, 0.0]], [0.0, 0.0], 0.0, [0.0, 0.0])
    plans = []
    for stop in (0.27, 0.23, 0.21):
        H = 10
        v = torch.zeros(H + 1, state.shape[0])
        v[:, 3:6] = state[3:6]
        v[:, 0] = (1.0 - stop) / (H * 0.1)
        plans.append(v)
    states = torch.stack(plans)[None]                # [1, 3, H+1, S]
    hard = LidarCost(layout, 0.1, heading="magnetometer", margin=0.05)(state, states)
    graded = LidarCost(layout, 0.1, heading="magnetometer", margin=0.05, graded=True)(
        state, states)
    hard, graded = hard.sum(-1)[0], graded.sum(-1)[0]
    assert hard[0] == 0 and hard[1] == hard[2] > 0          # the band: all alike
    assert graded[0] == 0 and 0 < graded[1] < graded[2] < hard[2]  # deeper costs more
    assert float(graded[1]) == pytest.approx(0.4, abs=1e-4)
    assert float(graded[2]) == pytest.approx(0.8, abs=1e-4)
    # with no margin the grading changes nothing
    flat = LidarCost(layout, 0.1, heading="magnetometer", graded=True)(state, states)
    assert torch.equal(flat, LidarCost(layout, 0.1, heading="magnetometer")(state, states))
    with pytest.raises(ValueError, match="graded"):
        LidarCost(layout, 0.1, heading="magnetometer", graded=1)
    with pytest.raises(ValueError, match="lidar_graded"):
        make_config("fast", lidar_graded="yes")
