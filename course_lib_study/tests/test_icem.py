"""iCEM's options on the core's CEM (`course_lib_study.icem`): elites kept across
iterations and decisions, coloured sampling noise, the "checked" return, and plans
followed for several decisions. Checked on models whose answer is known: from x = 0
going either way pays the same, so a CEM whose elites split between the two ways averages
them into a plan that goes neither way, the dithering measured on Goal1."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium.spaces import Box

from course_lib.planners import CEM, RobustCEM
from course_lib.protocols import Prediction
from course_lib_study import StudyConfig
from course_lib_study.agents import ReplanningAgent
from course_lib_study.icem import ICEM, RobustICEM


def study(**settings) -> StudyConfig:
    return StudyConfig().replace(**settings)


class TwoWays:
    """x moves by 0.1 a per step; the reward is the growth of |x|, whichever the sign."""

    state_dim, action_dim, n_members = 1, 1, 1
    device = torch.device("cpu")

    def __init__(self):
        self.calls = 0

    def predict(self, states, actions):
        self.calls += 1
        x = states + 0.1 * actions.clamp(-1, 1)
        return Prediction(x, x[..., 0].abs() - states[..., 0].abs(), torch.zeros(x.shape[:-1]))


def _distance_reached(seed: int, steps: int = 20, planner=ICEM, **kwargs) -> float:
    planner = planner(TwoWays(), [-1.0], [1.0], horizon=5, n_samples=50, n_elites=10,
                      n_iterations=3, seed=seed, **kwargs)
    x = np.zeros(1)
    for _ in range(steps):
        action, _ = planner.plan(x)
        x = x + 0.1 * np.clip(action, -1, 1)
    return abs(float(x[0]))  # at most 20 x 0.1 = 2


def test_kept_elites_and_the_best_sample_stop_the_dithering():
    plain = [_distance_reached(s, planner=CEM) for s in range(5)]
    # with every option off, iCEM draws and decides exactly as the core's CEM
    assert [_distance_reached(s) for s in range(5)] == plain
    kept = [_distance_reached(s, keep_elites=0.3, return_mode="best") for s in range(5)]
    # measured: plain 1.52-1.60, kept 1.85-1.93 of the 2.0 possible, on every seed
    assert min(kept) > max(plain) + 0.15, (plain, kept)
    coloured = [_distance_reached(s, keep_elites=0.3, return_mode="best", noise_beta=2.0)
                for s in range(5)]
    assert min(coloured) > max(plain) + 0.15, (plain, coloured)


def test_kept_elites_replace_fresh_samples_within_the_budget():
    model = TwoWays()
    planner = ICEM(model, [-1.0], [1.0], horizon=4, n_samples=20, n_elites=10,
                   n_iterations=2, var_threshold=0.0, keep_elites=0.3, seed=0)
    assert planner.n_keep == 3
    _, first = planner.plan(np.zeros(1))
    kept = planner._kept.clone()
    assert kept.shape == (3, 4, 1) and first.sequences.shape == (20, 4, 1)
    planner.n_iterations = 1  # the next decision's only samples: 17 fresh + 3 kept
    _, second = planner.plan(np.zeros(1))
    shifted = torch.cat([kept[:, 1:], kept[:, -1:]], dim=1).numpy()
    assert second.sequences.shape == (20, 4, 1)
    assert np.allclose(second.sequences[-3:], shifted)  # one step on, last action held
    assert model.calls == 3 * 4  # one batched call per horizon step and iteration
    planner.reset()
    assert planner._kept is None


def test_coloured_noise_is_unit_variance_and_smooth():
    def lag_one(beta):
        planner = ICEM(TwoWays(), [-1.0], [1.0], horizon=20, n_samples=4000,
                       noise_beta=beta, seed=0)
        z = planner.coloured_noise((4000, 20, 1))[..., 0]
        assert torch.allclose(z.std(dim=0), torch.ones(20, dtype=z.dtype), atol=1e-6)
        return float(torch.corrcoef(torch.stack([z[:, :-1].flatten(), z[:, 1:].flatten()]))[0, 1])

    white, pink, red = lag_one(0.0), lag_one(1.0), lag_one(2.0)
    assert abs(white) < 0.05 and white < pink < red and red > 0.7, (white, pink, red)
    samples = ICEM(TwoWays(), [-1.0], [1.0], horizon=6, n_samples=50, noise_beta=2.0,
                   seed=3).sample(torch.zeros(6, 1), torch.full((6, 1), 2.0))
    assert samples.min() >= -1.0 and samples.max() <= 1.0  # clipped to the bounds
    again = ICEM(TwoWays(), [-1.0], [1.0], horizon=6, n_samples=50, noise_beta=2.0,
                 seed=3).sample(torch.zeros(6, 1), torch.full((6, 1), 2.0))
    assert torch.equal(samples, again)  # same seed, same samples


def test_icem_settings_are_checked():
    with pytest.raises(ValueError, match=r"keep_elites: got 1.5, expected a number in \[0, 1\]"):
        ICEM(TwoWays(), [-1.0], [1.0], keep_elites=1.5)
    with pytest.raises(ValueError, match="noise_beta: got -1, expected a number >= 0"):
        ICEM(TwoWays(), [-1.0], [1.0], noise_beta=-1)
    with pytest.raises(ValueError, match=r"keep_elites: got -0.1, expected a number in \[0, 1\]"):
        study(keep_elites=-0.1)
    with pytest.raises(ValueError, match="noise_beta: got 'x', expected a number >= 0"):
        study(noise_beta="x")
    with pytest.raises(ValueError, match="return_mode: got 'checked'"):
        CEM(TwoWays(), [-1.0], [1.0], return_mode="checked")  # the core's CEM has no check


def test_the_config_builds_icem_only_when_an_option_asks_for_it():
    class Env:
        action_space = Box(-1.0, 1.0, (1,))

    model = TwoWays()
    cem = study(planner="cem", samples=20, elites=5)
    assert type(cem.make_planner(model, Env())) is CEM
    for option in ({"keep_elites": 0.2}, {"noise_beta": 1.0}, {"return_mode": "checked"}):
        planner = cem.replace(**option).make_planner(model, Env())
        assert type(planner) is ICEM, option
    kept = cem.replace(keep_elites=0.2, noise_beta=1.5).make_planner(model, Env())
    assert (kept.n_keep, kept.noise_beta) == (1, 1.5)
    robust = cem.replace(planner="rce", keep_elites=0.2).make_planner(model, Env())
    assert type(robust) is RobustICEM and isinstance(robust, RobustCEM)
    assert robust.objective.rule == "feasibility" and robust.return_mode == "best"
    with pytest.raises(ValueError, match="planner: got 'rs', but keep_elites"):
        study(planner="rs", keep_elites=0.2).make_planner(model, Env())


def test_replan_every_follows_one_plan_for_n_decisions():
    model = TwoWays()
    planner = CEM(model, [-1.0], [1.0], horizon=5, n_samples=30, n_elites=5,
                  n_iterations=2, var_threshold=0.0, seed=0)
    agent = ReplanningAgent(planner, replan_every=3)
    agent.reset(seed=0)
    x = np.zeros(1)
    first = agent.act(x)
    plan = agent.last_info.chosen.copy()
    actions = [first, agent.act(x), agent.act(x)]
    assert np.allclose(np.array(actions)[:, 0], plan[:3, 0])  # the plan's first 3 actions
    assert model.calls == 2 * 5  # one plan so far: 2 iterations x 5 steps
    mean, _ = planner.initial_distribution()  # the warm start moved on with them
    expected = np.concatenate([plan[3:], plan[-1:], plan[-1:]])[:4]
    assert np.allclose(mean.numpy()[:4], expected)
    agent.act(x)
    assert model.calls == 4 * 5  # the fourth decision plans again
    with pytest.raises(ValueError, match="replan_every: got 6, expected at most the horizon 5"):
        ReplanningAgent(planner, replan_every=6)
    with pytest.raises(ValueError, match="replan_every: got 0, expected an integer >= 1"):
        study(replan_every=0)
    with pytest.raises(ValueError, match="replan_every: got 6, expected at most horizon = 5"):
        study(replan_every=6, horizon=5)

    class Env:
        action_space = Box(-1.0, 1.0, (1,))

    assert study(replan_every=3).make_agent(model, Env()).replan_every == 3


class Obstacle:
    """(x, y): x goes on by 0.1 a step whatever the action, y moves by 0.1 a; a cost
    while 0.3 <= x <= 0.5 and |y| < 0.1, an obstacle straight ahead with a way round on
    either side; a small reward for staying near y = 0. Elites split between the two
    ways round, and their mean goes through the middle."""

    state_dim, action_dim, n_members = 2, 1, 1
    device = torch.device("cpu")

    def predict(self, states, actions):
        x = states[..., 0] + 0.1
        y = states[..., 1] + 0.1 * actions[..., 0].clamp(-1, 1)
        inside = (x >= 0.3 - 1e-6) & (x <= 0.5 + 1e-6) & (y.abs() < 0.1)
        return Prediction(torch.stack([x, y], -1), -0.01 * y.abs(), inside.float())


def test_checked_return_mode_never_executes_a_mean_the_model_scores_worse():
    state = np.zeros(2)
    mean_costs, checked = [], []
    for seed in range(6):
        kwargs = dict(horizon=5, n_samples=60, n_elites=12, n_iterations=3, seed=seed)
        plain = CEM(Obstacle(), [-1.0], [1.0], **kwargs)
        _, info = plain.plan(state)
        mean_costs.append(float(plain.evaluate(state, torch.as_tensor(info.chosen[None]))[1][0]))
        safe = ICEM(Obstacle(), [-1.0], [1.0], return_mode="checked", **kwargs)
        _, info = safe.plan(state)
        best = int(np.argmax(info.scores))
        score = float(safe.evaluate(state, torch.as_tensor(info.chosen[None]))[2][0])
        checked.append((float(info.chosen_cost), score, float(info.scores[best])))
    # measured: the mean runs into the obstacle on 5 of 6 seeds; checked never does
    assert sum(c > 0 for c in mean_costs) >= 4, mean_costs
    assert all(c == 0 and score >= best - 1e-6 for c, score, best in checked), checked


def test_checked_return_mode_keeps_the_mean_when_no_sample_beats_it():
    class Flat(Obstacle):  # every plan scores 0: nothing beats the mean
        def predict(self, states, actions):
            out = super().predict(states, actions)
            return Prediction(out.next_states, out.rewards * 0, out.costs * 0)

    kwargs = dict(horizon=5, n_samples=40, n_elites=8, n_iterations=3, seed=1)
    _, plain = CEM(Flat(), [-1.0], [1.0], **kwargs).plan(np.zeros(2))
    _, checked = ICEM(Flat(), [-1.0], [1.0], return_mode="checked", **kwargs).plan(np.zeros(2))
    assert np.array_equal(plain.chosen, checked.chosen)
    assert study(return_mode="checked").plan.return_mode == "checked"
    with pytest.raises(ValueError, match="return_mode: got 'top', expected one of "
                                         r"\('mean', 'best', 'checked'\)"):
        study(return_mode="top")
