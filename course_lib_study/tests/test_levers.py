"""The study's levers outside the model, each checked to do what it says: the
ensemble-disagreement penalty, the shield inside the learning loop, every lever at once
in one run, the nearest readings appended to the state, random actions held for several
decisions; and the two study scripts that read episodes back (stalls, plan checks)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import course_lib
from course_lib.envs.point_mass import PointMassEnv
from course_lib.mpc.agent import RandomAgent
from course_lib.mpc.loop import train
from course_lib.mpc.runfolder import RunFolder
from course_lib.planners import Objective
from course_lib.safety import Shield, ShieldedAgent, SimulatorSource, grid_candidates
from course_lib_study import StudyConfig, StudyModel, make_config
from course_lib_study.agents import HeldRandomAgent
from course_lib_study.wrappers import NearestReading

PM = "course_lib/PointMass-v0"


def study(**settings) -> StudyConfig:
    """A `StudyConfig` with settings given by flat name."""
    return StudyConfig().replace(**settings)


# ------------------------------------------------------------------ the objective
def test_disagreement_penalty_adds_beta_times_the_members_spread():
    rewards = torch.zeros(3, 2, 4)
    costs = torch.zeros(3, 2, 4)
    costs[:, 1, 0] = torch.tensor([0.0, 1.0, 2.0])   # sequence 1: members disagree
    costs[:, 0, 0] = 1.0                             # sequence 0: members agree on 1
    plain = Objective().totals(rewards, costs)[1]
    wary = Objective(disagreement=2.0).totals(rewards, costs)[1]
    assert torch.allclose(plain, torch.tensor([1.0, 1.0]))
    spread = torch.tensor([0.0, 1.0, 2.0]).std(unbiased=False)
    assert torch.allclose(wary, torch.tensor([1.0, 1.0 + 2.0 * spread]))
    assert Objective(disagreement=2.0).rank(*Objective(disagreement=2.0).totals(
        rewards, costs)).tolist() == [0, 1]
    with pytest.raises(ValueError, match="disagreement: got -1"):
        Objective(disagreement=-1)
    # the run's setting reaches the planner's objective
    assert study(disagreement_penalty=1.5).plan.make_objective().disagreement == 1.5


# ------------------------------------------------------------------ the shield in the loop
def test_shield_filter_passes_safe_actions_and_replaces_unsafe_ones():
    env = PointMassEnv()
    env.reset(seed=0)
    # park the puck just left of the hazard, at rest: pushing right enters it
    hx, hy = env.hazard_positions[0]
    env.set_state(np.array([hx - env.hazard_radii[0] - 0.03, hy, 0.0, 0.0]))
    shield = Shield(SimulatorSource(env), grid_candidates((-1, -1), (1, 1), 3),
                    lookahead=3, seed=0)
    toward = np.array([1.0, 0.0])
    away = np.array([-1.0, 0.0])
    assert np.array_equal(shield.filter(away), away)
    replaced = shield.filter(toward)
    assert not np.array_equal(replaced, toward)
    assert replaced[0] < 1.0
    assert shield.stats.fallbacks == 1 and shield.stats.decisions == 2


def test_shield_settings_are_checked_and_pick_the_shielded_phases():
    with pytest.raises(ValueError, match="shield: got 'always'"):
        study(shield="always")
    with pytest.raises(ValueError, match="shield_source: got 'oracle'"):
        study(shield_source="oracle")
    with pytest.raises(ValueError, match="shield_lookahead: got 0"):
        study(shield_lookahead=0)
    # a model setting smuggled in through the flat form's model_extra is refused
    with pytest.raises(ValueError, match="model: unknown settings \\['separate_cost'\\]"):
        StudyConfig.from_dict({"model_extra": {"separate_cost": True}})
    env = PointMassEnv()
    model = StudyModel(4, 2, study(hidden_sizes=(8,)).model_config())

    def shielded(config) -> list[bool]:
        """Which phases run shielded: random exploration, then MPC (whose agent the
        evaluation episodes use too)."""
        return [isinstance(config.random_agent(env), ShieldedAgent),
                isinstance(config.make_agent(model, env), ShieldedAgent)]

    assert shielded(study()) == [False, False]
    assert shielded(study(shield="random")) == [True, False]
    assert shielded(study(shield="mpc")) == [False, True]
    assert shielded(study(shield="both")) == [True, True]


def test_the_loop_runs_every_lever_at_once(tmp_path):
    cfg = make_config("fast", mode="ci", env_id=PM, planner="cem", elites=10,
                      cost_head="classifier", cost_lookahead=3, onpolicy_repeat=2,
                      separate_reward=True, separate_cost=True, ensemble_size=2,
                      disagreement_penalty=1.0, shield="both", random_hold=3,
                      progress=False, verbose=False, threads=1)
    result = train(cfg, out=tmp_path / "run")
    assert result.summary["episodes"] == 1
    # the shielded random phase keeps random_hold: its safe actions are held 3 decisions
    actions = RunFolder(tmp_path / "run").load_episode(1, "random", 0)[1]["actions"]
    change = np.flatnonzero(np.any(np.diff(actions, axis=0) != 0, axis=1)) + 1
    runs = np.diff(np.concatenate([[0], change, [len(actions)]]))
    assert runs.max() <= 3 and (runs == 3).mean() > 0.5, runs
    model_cfg = cfg.model_config()
    assert (model_cfg.separate_cost, model_cfg.cost_lookahead, model_cfg.onpolicy_repeat) == (
        True, 3, 2)
    # the run folder holds the study's config and its model
    folder = RunFolder(tmp_path / "run")
    assert folder.config(StudyConfig) == cfg
    model = StudyModel.load(folder.checkpoint_path(2), device="cpu")
    assert model.n_members == 2 and model.config.separate_cost
    # a shielded random phase: the agent is the shield's own random exploration
    agent = ShieldedAgent(Shield(SimulatorSource(PointMassEnv()), grid_candidates(
        (-1, -1), (1, 1), 3), lookahead=2))
    assert agent.last_info is None


# ------------------------------------------------------------------ nearest readings
def test_nearest_reading_appends_each_lidars_largest_bin():
    env = NearestReading(course_lib.make("course_lib/SafeCarGoal1-v0"),
                         "hazards_lidar,goal_lidar")
    assert env.observation_space.shape == (74,)
    assert env.obs_layout["hazards_nearest"] == slice(72, 73)
    assert env.obs_layout["goal_nearest"] == slice(73, 74)
    obs, _ = env.reset(seed=3)
    for _ in range(3):
        obs, *_ = env.step(np.array([0.5, 0.3]))
    assert obs[72] == obs[40:56].max() and obs[73] == obs[24:40].max()
    assert env.hazard_radius == 0.2  # other attributes pass through
    with pytest.raises(ValueError, match="lidars: got 'hazards', expected names from"):
        NearestReading(course_lib.make("course_lib/SafeCarGoal1-v0"), "hazards")
    with pytest.raises(ValueError, match=r"lidars: got 'hazards_lidar', expected names from \[\]"):
        NearestReading(PointMassEnv(), "hazards_lidar")  # a layout without lidars
    with pytest.raises(ValueError, match="env: got object without obs_layout"):
        NearestReading(object(), "hazards_lidar")
    cfg = make_config("best", mode="ci", env_id="course_lib/SafeCarGoal1-v0",
                      obs_nearest="hazards_lidar", cost_input="next_state",
                      cost_features="hazards_nearest")
    run_env = cfg.make_env()
    assert run_env.observation_space.shape == (73,) and run_env.k == 4
    assert cfg.model_config(run_env.obs_layout).cost_features == (72,)


def test_random_hold_keeps_each_action_for_hold_decisions():
    from gymnasium.spaces import Box

    space = Box(-1.0, 1.0, (2,))
    agent = HeldRandomAgent(space, hold=3)
    agent.reset(seed=5)
    acts = np.array([agent.act(None) for _ in range(7)])
    assert np.array_equal(acts[0], acts[2]) and not np.array_equal(acts[2], acts[3])
    assert np.array_equal(acts[3], acts[5]) and not np.array_equal(acts[5], acts[6])
    agent.reset(seed=5)  # same seed, same actions, and a fresh hold
    assert np.array_equal(np.array([agent.act(None) for _ in range(7)]), acts)
    plain = RandomAgent(space)
    plain.reset(seed=5)
    assert np.array_equal(plain.act(None), acts[0])  # hold=1 draws as before
    with pytest.raises(ValueError, match="random_hold"):
        study(random_hold=0)

    class Env:  # what random_agent reads of an env
        action_space = space

    held = study(random_hold=3).random_agent(Env())
    held.reset(seed=5)
    assert np.array_equal(np.array([held.act(None) for _ in range(7)]), acts)


# ------------------------------------------------------------------ the study scripts
def test_stall_statistics_separate_hovering_from_driving():
    """`course_lib_study.scripts.study_stalls`: the share of decisions close to a hazard
    and the speed, for low-return episodes and the others, and their correlation with
    the return."""
    from course_lib_study.scripts import study_stalls as stalls

    lidar, speed = slice(2, 4), slice(0, 2)

    def episode(close: int, v: float, ret: float) -> dict:
        states = np.zeros((10, 4))
        states[:, 0] = v
        states[:close, 3] = 0.9  # the largest bin: close to a hazard for `close` steps
        return stalls.episode_stats(states, np.full(10, ret / 10), np.zeros(10), lidar,
                                    speed, 0.85)

    e = episode(7, 0.2, 3.0)
    assert (e["share_near"], e["speed"]) == (0.7, 0.2) and e["return"] == pytest.approx(3.0)
    eps = [episode(8, 0.1, 2.0), episode(6, 0.2, 5.0), episode(1, 0.4, 20.0),
           episode(2, 0.4, 18.0)]
    out = stalls.summarise(eps, low=10.0)
    assert out["low_return"]["episodes"] == 2 and out["others"]["episodes"] == 2
    assert out["low_return"]["share_near"] == pytest.approx(0.7)
    assert out["others"]["share_near"] == pytest.approx(0.15)
    assert out["corr_return_share_near"] < -0.9
    empty = stalls.summarise([episode(1, 0.4, 20.0)] * 3, low=10.0)
    assert empty["low_return"] == {"episodes": 0, "return": None, "cost": None,
                                   "share_near": None, "speed": None}
    assert empty["corr_return_share_near"] is None  # no spread, no correlation
    # the goal's bearing from the brightest of 16 goal-lidar bins (bin 0: just left of ahead)
    goal = np.zeros((4, 16))
    goal[[0, 1, 2, 3], [0, 15, 8, 5]] = 1.0
    assert np.allclose(stalls.goal_angle(goal), [11.25, -11.25, -168.75, 123.75])
    states = np.zeros((4, 20))
    states[:, 4:] = goal
    e = stalls.episode_stats(states, np.zeros(4), np.zeros(4), lidar, speed, 0.85,
                             slice(4, 20))
    assert e["share_away"] == 0.5  # bins 8 and 5 lie behind, 0 and 15 ahead


def test_plan_check_sets_open_loop_plans_against_the_closed_loop():
    """`course_lib_study.scripts.study_plans`: the closed loop's return over the H
    decisions after each check, and the means over checks (all, and in low-return
    episodes)."""
    from course_lib_study.scripts import study_plans as plans

    rewards = np.arange(10, dtype=float)
    assert plans.realised(rewards, [0, 4, 8], 3) == [3.0, 15.0, 17.0]  # cut at the end
    rows = [{"predicted_chosen": 0.4, "open_loop_chosen": 0.3, "open_loop_best": 0.35,
             "closed_loop": 0.0, "episode_return": 2.0},
            {"predicted_chosen": 0.6, "open_loop_chosen": 0.5, "open_loop_best": 0.45,
             "closed_loop": 0.5, "episode_return": 20.0}]
    out = plans.summarise(rows)
    assert out["decisions"] == 2 and out["closed_loop"] == pytest.approx(0.25)
    assert out["low_return"]["decisions"] == 1
    assert out["low_return"]["open_loop_chosen"] == pytest.approx(0.3)
    assert out["low_return"]["closed_loop"] == 0.0
