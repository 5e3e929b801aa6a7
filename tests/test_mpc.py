"""The MPC agent, the episode runner, action repeat and the run configuration (thesis 3.3-3.4)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import course_lib
from course_lib.mpc import (
    ActionRepeat,
    MPCAgent,
    RandomAgent,
    RunConfig,
    make_agent,
    make_config,
    run_episode,
)
from course_lib.planners import RandomShooting, make_planner

PM = "course_lib/PointMass-v0"


@pytest.fixture
def env():
    return course_lib.make(PM)


def test_agent_replans_every_step_and_applies_the_first_action(env):
    planner = make_planner("rs", env.true_model(), env.action_space, horizon=5, n_samples=50)
    agent = MPCAgent(planner, env.action_space)
    calls = []
    original = planner.plan

    def counting(state):
        action, info = original(state)
        calls.append((np.asarray(state).copy(), action, info))
        return action, info

    planner.plan = counting
    ep = run_episode(env, agent, seed=0, max_steps=20)
    assert ep.decisions == len(calls) == 20               # one plan per env step
    for (state, action, info), s, a in zip(calls, ep.states, ep.actions, strict=True):
        np.testing.assert_allclose(state, s, rtol=1e-6)  # planned from the observed state
        np.testing.assert_allclose(action, info.chosen[0], rtol=1e-6)
        np.testing.assert_allclose(a, action, rtol=1e-6)


def test_mpc_on_the_true_model_reaches_the_goal_safely(env):
    agent = MPCAgent(make_planner("rs", env.true_model(), env.action_space), env.action_space)
    ep = run_episode(env, agent, seed=1)
    assert ep.goals == 1 and ep.ep_cost == 0 and ep.env_steps < 120
    assert ep.plan_ms > 0 and ep.plan_s < ep.wall_s


def test_agent_refuses_a_planner_for_another_action_space(env):
    planner = RandomShooting(env.true_model(), [-0.5, -0.5], [0.5, 0.5])
    with pytest.raises(ValueError, match="action_low"):
        MPCAgent(planner, env.action_space)
    with pytest.raises(ValueError, match="planner"):
        MPCAgent("rs")


def test_run_episode_is_deterministic_and_shaped(env):
    a = run_episode(env, RandomAgent(env.action_space), seed=3)
    b = run_episode(env, RandomAgent(env.action_space), seed=3)
    np.testing.assert_array_equal(a.states, b.states)
    assert a.ep_return == b.ep_return and a.ep_cost == b.ep_cost
    T = a.decisions
    assert a.states.shape == a.next_states.shape == (T, 4) and a.actions.shape == (T, 2)
    assert a.rewards.shape == a.costs.shape == a.dones.shape == (T,)
    assert a.dones[-1] and not a.dones[:-1].any()
    np.testing.assert_array_equal(a.states[1:], a.next_states[:-1])
    assert a.ep_return == pytest.approx(float(a.rewards.sum()), rel=1e-5)


def test_action_repeat_holds_the_action_and_adds_up(env):
    plain, held = course_lib.make(PM), ActionRepeat(course_lib.make(PM), 4)
    plain.reset(seed=5)
    held.reset(seed=5)
    action = np.array([1.0, 0.3])
    reward = cost = 0.0
    for _ in range(4):
        obs, r, c, *_ = plain.step(action)
        reward, cost = reward + r, cost + c
    obs4, r4, c4, term, trunc, info = held.step(action)
    np.testing.assert_allclose(obs4, obs)
    assert r4 == pytest.approx(reward) and c4 == cost and info["env_steps"] == 4
    assert held.dt == plain.dt and held.goal_position.tolist() == [1.5, 0.0]  # passes through
    ep = run_episode(held, RandomAgent(held.action_space), seed=0, max_steps=41)
    assert ep.env_steps == 44 and ep.decisions == 11      # the cap is met within one block
    with pytest.raises(ValueError, match="action_repeat"):
        ActionRepeat(plain, 0)


def test_action_repeat_counts_goals_and_ends_with_the_episode():
    env = ActionRepeat(course_lib.make(PM, max_episode_steps=10), 4)
    env.reset(seed=0)
    steps = []
    while True:
        *_, term, trunc, info = env.step([0.0, 0.0])
        steps.append(info["env_steps"])
        if term or trunc:
            break
    assert steps == [4, 4, 2]


def test_thesis_preset_has_the_thesis_numbers():
    cfg = make_config("thesis", mode="interactive")
    model, plan, loop = cfg.model, cfg.plan, cfg.loop
    assert model.hidden_sizes == (500, 500, 500) and model.activation == "relu"
    assert (model.lr, model.batch_size, model.epochs, model.test_fraction) == (1e-4, 128, 100, 0.2)
    assert (plan.planner, plan.horizon, plan.samples) == ("rs", 5, 100)
    assert (loop.random_episodes, loop.episodes_per_iteration, loop.eval_episodes) == (200, 200, 50)
    assert loop.replay_buffer and loop.action_repeat == 1
    assert cfg.env_id == "course_lib/SafeCarGoal1-v0"


def test_settings_are_grouped_and_named_flat():
    cfg = make_config("fast", mode="interactive", horizon=8, plan={"samples": 30},
                      model={"init_std": 0.05})
    assert (cfg.plan.horizon, cfg.plan.samples, cfg.model.init_std) == (8, 30, 0.05)
    assert cfg.get("horizon") == 8 and cfg.get("init_std") is None  # the planner's sigma
    assert cfg.model.seed == cfg.seed and cfg.replace(seed=3).model.seed == 3
    assert "seed" not in cfg.to_dict()["model"]  # one place for the seed
    fields_per_group = {g: len(dataclasses.fields(k)) for g, k in RunConfig.GROUPS.items()}
    own = len(dataclasses.fields(RunConfig)) - len(RunConfig.GROUPS)
    assert own + fields_per_group["loop"] + fields_per_group["plan"] <= 35, fields_per_group
    with pytest.raises(ValueError, match="model: unknown settings \\['seed'\\]"):
        cfg.replace(model={"seed": 1})


def test_old_flat_configs_load_and_study_settings_are_named():
    flat = {**{k: v for k, v in make_config("thesis", mode="interactive").to_dict().items()
               if k not in ("loop", "plan", "model", "kind")},
            "horizon": 7, "hidden_sizes": [64, 64], "model_extra": {"loss": "huber"},
            "cost_source": "model", "random_hold": 1}  # study settings at "off" load
    cfg = RunConfig.from_dict(flat)
    assert (cfg.plan.horizon, cfg.model.hidden_sizes, cfg.model.loss) == (7, (64, 64), "huber")
    with pytest.raises(ValueError, match="random_hold: got 4, a setting of course_lib_study"):
        RunConfig.from_dict({**flat, "random_hold": 4})
    with pytest.raises(ValueError, match="made by 'course_lib_study'"):
        RunConfig.from_dict({"kind": "course_lib_study"})


def test_ci_mode_shrinks_presets_but_explicit_values_win():
    fast = make_config("fast", mode="interactive")
    ci = make_config("fast", mode="ci")
    assert ci.loop.random_episodes < fast.loop.random_episodes
    assert ci.model.epochs < fast.model.epochs
    assert ci.loop.max_episode_steps is not None
    assert ci.model.hidden_sizes != fast.model.hidden_sizes
    mine = make_config("fast", mode="ci", epochs=7, horizon=9)
    assert mine.model.epochs == 7 and mine.plan.horizon == 9
    assert make_config("thesis", mode="ci").plan.samples <= 50


def test_config_round_trips_and_rejects_bad_values():
    cfg = make_config("fast", mode="interactive", planner="cem", action_repeat=4,
                      cost_head="classifier", objective="feasibility", cost_threshold=0.5)
    assert RunConfig.from_dict(cfg.to_dict()) == cfg
    for bad, name in [({"horizon": 0}, "horizon"), ({"samples": -1}, "samples"),
                      ({"planner": "mppi"}, "planner"), ({"elites": 500, "planner": "cem"},
                                                         "elites"),
                      ({"lr": 0.0}, "lr"), ({"cost_head": "x"}, "cost_head"),
                      ({"objective": "max"}, "objective"), ({"alpha": 1.0}, "alpha"),
                      ({"max_episode_steps": 0}, "max_episode_steps"),
                      ({"model": {"nope": 1}}, "model")]:
        with pytest.raises(ValueError, match=name):
            make_config("fast", mode="interactive", **bad)
    with pytest.raises(ValueError, match="preset"):
        make_config("slow")
    with pytest.raises(ValueError, match="unknown"):
        RunConfig.from_dict({"horizn": 5})
    with pytest.raises(ValueError, match="horizn: not a setting"):
        make_config("fast", horizn=5)


def test_make_agent_builds_each_planner_with_its_objective(env):
    model = env.true_model()
    for name, kind in (("rs", "RandomShooting"), ("cem", "CEM"), ("rce", "RobustCEM")):
        cfg = make_config("fast", mode="interactive", planner=name, samples=40, elites=4,
                          cost_penalty=2.5, discount=0.9)
        agent = make_agent(cfg, model, env)
        assert type(agent.planner).__name__ == kind
        assert agent.planner.objective.discount == 0.9
    rce = make_agent(make_config("fast", mode="interactive", planner="rce", cost_threshold=0.3),
                     model, env).planner
    assert rce.objective.rule == "feasibility" and rce.objective.worst_case
    assert rce.objective.cost_threshold == 0.3
