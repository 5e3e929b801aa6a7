"""The cost read off the lidar along the predicted motion (`course_lib_study.lidar.cost`):
equal to the env's cost on true states, its modes, margin and graded band, its memory of
past readings, and how the run's config hands it to the planner."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from course_lib.envs.lidar import pseudo_lidar
from course_lib.planners import CEM, rollout
from course_lib_study import make_config
from course_lib_study.lidar import LidarCost, cover_lidar
from course_lib_study.tests.lidar_helpers import nearest

CAR = "course_lib/SafeCarGoal1-v0"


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
    cfg = make_config("best", mode="ci", env_id=CAR, **overrides)
    env = cfg.make_env()
    model = cfg.make_model(env.observation_space.shape[0], env.action_space.shape[0], env)
    return cfg, env, model, cfg.make_agent(model, env)


def _first_plan(env, agent, seed: int = 3):
    obs, _ = env.reset(seed=seed)
    agent.reset(seed=seed)
    return obs, agent.act(obs), agent.last_info


def test_the_planner_plans_with_the_lidar_cost_and_the_config_wires_it():
    cfg, env, model, agent = _wired(cost_source="lidar", lidar_margin=0.05)
    lc = agent.planner.cost_fn
    assert isinstance(lc, LidarCost) and lc.substeps == 4 and lc.mode == "replace"
    assert lc.decode == "peaks"
    covered = cfg.replace(lidar_decode="cover").make_agent(model, env)
    assert covered.planner.cost_fn.decode == "cover"
    assert cfg.replace(cost_source="lidar_max").make_agent(model, env).planner.cost_fn.mode \
        == "max"
    with pytest.raises(ValueError, match="lidar_decode"):
        cfg.replace(lidar_decode="all")
    assert lc.radius == pytest.approx(0.25) and lc.dt == pytest.approx(4 * 0.04)
    assert cfg.replace(cost_source="model").make_agent(model, env).planner.cost_fn is None
    obs, a1, info = _first_plan(env, agent)
    # the planner's costs are the lidar's: re-score the chosen sequence by hand
    s = torch.tensor(obs, dtype=torch.float32)
    seq = torch.tensor(info.chosen)[None]
    expected = lc(s, rollout(model, s, seq, keep_states=True).states).sum()
    if not math.isnan(info.chosen_cost):
        assert info.chosen_cost == pytest.approx(float(expected))
    _, costs, _, _ = agent.planner.evaluate(obs, seq)
    assert float(costs[0]) == pytest.approx(float(expected), rel=1e-5, abs=1e-5)
    # same seed, same plan
    agent.reset(seed=3)
    assert np.array_equal(agent.act(obs), a1)
    with pytest.raises(ValueError, match="cost_source"):
        make_config("fast", cost_source="map")
    with pytest.raises(ValueError, match="lidar_margin"):
        make_config("fast", lidar_margin=-0.1)
    pm = make_config("fast", mode="ci", env_id="course_lib/PointMass-v0", cost_source="lidar")
    pm_env = pm.make_env()
    pm_model = pm.make_model(pm_env.observation_space.shape[0], pm_env.action_space.shape[0])
    with pytest.raises(ValueError, match="cost_source.*no hazard lidar"):
        pm.make_agent(pm_model, pm_env)


def test_a_bad_cost_fn_is_refused():
    cfg = make_config("fast", mode="ci", env_id=CAR)
    env = cfg.make_env()
    model = cfg.make_model(env.observation_space.shape[0], env.action_space.shape[0], env)
    with pytest.raises(ValueError, match="cost_fn"):
        CEM(model, env.action_space.low, env.action_space.high, cost_fn=3)
    planner = CEM(model, env.action_space.low, env.action_space.high, n_samples=20,
                  n_elites=4, cost_fn=lambda s, states, c: c[..., :1])
    with pytest.raises(ValueError, match="cost_fn: returned shape"):
        planner.plan(env.reset(seed=0)[0])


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
    assert nearest(kept, a) < 1e-6 and nearest(kept, b) < 1e-6   # both hazards stay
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


def test_the_planner_forgets_the_memory_at_an_episodes_start():
    """The config hands the planner a cost with a memory; the agent's reset (an episode's
    start) and a decision without a plan make it forget."""
    cfg, env, model, agent = _wired(cost_source="lidar", lidar_decode="cover", lidar_memory=5,
                                    samples=20, elites=4, cem_iterations=1)
    lc = agent.planner.cost_fn
    assert lc.memory == 5
    obs, _ = env.reset(seed=3)
    agent.reset(seed=3)
    for _ in range(3):
        obs, *_ = env.step(agent.act(obs))
    assert lc._past                          # readings of the decisions so far
    agent.reset(seed=4)
    assert lc._past == [] and lc._last is None
    lc.hazards(torch.tensor(obs, dtype=torch.float32))
    agent.planner.advance()
    assert lc._past == [] and lc._last is None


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
    _, _, _, agent = _wired(cost_source="lidar", lidar_graded=True)
    assert agent.planner.cost_fn.graded
