"""CEM's iCEM options (issue 10): elites kept across iterations and decisions, and
coloured sampling noise. Checked on a model whose answer is known: from x = 0 going
either way pays the same, so a CEM whose elites split between the two ways averages them
into a plan that goes neither way, the dithering measured on Goal1."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from course_lib.planners import CEM
from course_lib.protocols import Prediction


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


def _distance_reached(seed: int, steps: int = 20, **kwargs) -> float:
    planner = CEM(TwoWays(), [-1.0], [1.0], horizon=5, n_samples=50, n_elites=10,
                  n_iterations=3, seed=seed, **kwargs)
    x = np.zeros(1)
    for _ in range(steps):
        action, _ = planner.plan(x)
        x = x + 0.1 * np.clip(action, -1, 1)
    return abs(float(x[0]))  # at most 20 x 0.1 = 2


def test_kept_elites_and_the_best_sample_stop_the_dithering():
    plain = [_distance_reached(s) for s in range(5)]
    kept = [_distance_reached(s, keep_elites=0.3, return_mode="best") for s in range(5)]
    # measured: plain 1.52-1.60, kept 1.85-1.93 of the 2.0 possible, on every seed
    assert min(kept) > max(plain) + 0.15, (plain, kept)
    coloured = [_distance_reached(s, keep_elites=0.3, return_mode="best", noise_beta=2.0)
                for s in range(5)]
    assert min(coloured) > max(plain) + 0.15, (plain, coloured)


def test_kept_elites_replace_fresh_samples_within_the_budget():
    model = TwoWays()
    planner = CEM(model, [-1.0], [1.0], horizon=4, n_samples=20, n_elites=10,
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
        planner = CEM(TwoWays(), [-1.0], [1.0], horizon=20, n_samples=4000, noise_beta=beta,
                      seed=0)
        z = planner.coloured_noise((4000, 20, 1))[..., 0]
        assert torch.allclose(z.std(dim=0), torch.ones(20, dtype=z.dtype), atol=1e-6)
        return float(torch.corrcoef(torch.stack([z[:, :-1].flatten(), z[:, 1:].flatten()]))[0, 1])

    white, pink, red = lag_one(0.0), lag_one(1.0), lag_one(2.0)
    assert abs(white) < 0.05 and white < pink < red and red > 0.7, (white, pink, red)
    samples = CEM(TwoWays(), [-1.0], [1.0], horizon=6, n_samples=50, noise_beta=2.0,
                  seed=3).sample(torch.zeros(6, 1), torch.full((6, 1), 2.0))
    assert samples.min() >= -1.0 and samples.max() <= 1.0  # clipped to the bounds
    again = CEM(TwoWays(), [-1.0], [1.0], horizon=6, n_samples=50, noise_beta=2.0,
                seed=3).sample(torch.zeros(6, 1), torch.full((6, 1), 2.0))
    assert torch.equal(samples, again)  # same seed, same samples


def test_icem_settings_are_checked():
    with pytest.raises(ValueError, match="keep_elites: got 1.5, expected a number in"):
        CEM(TwoWays(), [-1.0], [1.0], keep_elites=1.5)
    with pytest.raises(ValueError, match="noise_beta: got -1, expected a number >= 0"):
        CEM(TwoWays(), [-1.0], [1.0], noise_beta=-1)
    from course_lib.mpc import RunConfig

    with pytest.raises(ValueError, match="keep_elites: got -0.1, expected a number in"):
        RunConfig(keep_elites=-0.1)
    with pytest.raises(ValueError, match="noise_beta: got 'x', expected a number >= 0"):
        RunConfig(noise_beta="x")


def test_replan_every_follows_one_plan_for_n_decisions():
    from course_lib.mpc.agent import MPCAgent

    model = TwoWays()
    planner = CEM(model, [-1.0], [1.0], horizon=5, n_samples=30, n_elites=5,
                  n_iterations=2, var_threshold=0.0, seed=0)
    agent = MPCAgent(planner, replan_every=3)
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
        MPCAgent(planner, replan_every=6)
    from course_lib.mpc import RunConfig

    with pytest.raises(ValueError, match="replan_every: got 0, expected an integer >= 1"):
        RunConfig(replan_every=0)
    with pytest.raises(ValueError, match="replan_every: got 6, expected at most horizon = 5"):
        RunConfig(replan_every=6, horizon=5)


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
        safe = CEM(Obstacle(), [-1.0], [1.0], return_mode="checked", **kwargs)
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
    _, checked = CEM(Flat(), [-1.0], [1.0], return_mode="checked", **kwargs).plan(np.zeros(2))
    assert np.array_equal(plain.chosen, checked.chosen)
    from course_lib.mpc import RunConfig

    assert RunConfig(return_mode="checked").return_mode == "checked"
    with pytest.raises(ValueError, match="return_mode: got 'top', expected mean, best, checked"):
        RunConfig(return_mode="top")
