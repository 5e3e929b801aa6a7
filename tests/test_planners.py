"""Planners on models whose dynamics we know exactly (thesis 1.4-1.5).

The models here are real `BatchedModel`s (a 2-D double integrator with a hazard disk on the
straight line from the start to the goal), not mocks: their closed form lets each test say
what the right plan is. State (x, y, vx, vy); action an acceleration in [-1, 1]^2; reward the
progress towards the goal; cost 1 inside the hazard.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from course_lib.planners import CEM, Objective, RandomShooting, RobustCEM, make_planner, rollout
from course_lib.protocols import BatchedModel, Prediction

GOAL = (1.0, 0.0)
HAZARD = (0.5, 0.0)
LOW, HIGH = [-1.0, -1.0], [1.0, 1.0]
START = np.zeros(4)


class DoubleIntegrator:
    """Exact point-mass model; counts its batched calls."""

    state_dim, action_dim, n_members = 4, 2, 1
    device = torch.device("cpu")

    def __init__(self, dt: float = 0.1, hazard_radius: float = 0.2):
        self.dt, self.hazard_radius, self.calls = dt, hazard_radius, 0

    def step(self, states, actions, radius):
        pos, vel = states[..., :2], states[..., 2:]
        vel2 = vel + self.dt * actions
        pos2 = pos + self.dt * vel2
        goal, hazard = torch.tensor(GOAL), torch.tensor(HAZARD)
        reward = (pos - goal).norm(dim=-1) - (pos2 - goal).norm(dim=-1)
        cost = ((pos2 - hazard).norm(dim=-1) < radius).float()
        return Prediction(torch.cat([pos2, vel2], -1), reward, cost)

    def predict(self, states, actions):
        self.calls += 1
        return self.step(states, actions, self.hazard_radius)


class TwoMemberEnsemble(DoubleIntegrator):
    """Two exact members that disagree on the hazard's size (a small and a large disk)."""

    n_members = 2

    def __init__(self, radii=(0.05, 0.3)):
        super().__init__()
        self.radii = radii

    def predict(self, states, actions):
        assert states.shape[0] == 2 and actions.shape[0] == 2
        self.calls += 1
        parts = [self.step(states[e], actions[e], r) for e, r in enumerate(self.radii)]
        return Prediction(*(torch.stack(p) for p in zip(*parts, strict=True)))


def test_models_meet_the_protocol():
    assert isinstance(DoubleIntegrator(), BatchedModel)
    assert isinstance(TwoMemberEnsemble(), BatchedModel)


def test_rollout_is_one_call_per_step_and_matches_stepping_one_by_one():
    model = DoubleIntegrator()
    actions = torch.rand(7, 4, 2, generator=torch.Generator().manual_seed(0)) * 2 - 1
    roll = rollout(model, START, actions, keep_states=True)
    assert model.calls == 4                         # H calls, whatever K
    assert roll.rewards.shape == roll.costs.shape == (1, 7, 4)
    assert roll.states.shape == (1, 7, 5, 4)
    s = torch.zeros(4)
    for j in range(4):                              # sequence 3, one sample at a time
        pred = model.step(s[None], actions[3, j][None], model.hazard_radius)
        assert torch.allclose(pred.rewards[0], roll.rewards[0, 3, j])
        s = pred.next_states[0]
    assert torch.allclose(s, roll.states[0, 3, -1])


def test_rollout_of_an_ensemble_gives_every_member_every_sequence():
    model = TwoMemberEnsemble()
    actions = torch.zeros(5, 3, 2)
    actions[:, :, 0] = 1.0                          # straight at the hazard
    roll = rollout(model, [0.3, 0, 0.5, 0], actions)
    assert roll.costs.shape == (2, 5, 3) and model.calls == 3
    assert roll.costs[1].sum() > roll.costs[0].sum()    # the large disk sees more cost


def test_random_shooting_returns_the_best_of_its_samples():
    planner = RandomShooting(DoubleIntegrator(), LOW, HIGH, horizon=6, n_samples=64, seed=1)
    action, info = planner.plan(START)
    assert info.sequences.shape == (64, 6, 2) and info.returns.shape == (64,)
    best = int(np.argmax(info.scores))
    np.testing.assert_allclose(info.chosen, info.sequences[best])
    np.testing.assert_allclose(action, info.sequences[best, 0], rtol=1e-6)
    assert info.chosen_return == pytest.approx(info.returns.max() if info.costs.max() == 0
                                               else info.returns[best])
    # The chosen J_r really is what the model predicts for that sequence.
    roll = rollout(planner.model, START, torch.as_tensor(info.chosen)[None])
    assert float(roll.rewards.sum()) == pytest.approx(info.chosen_return, abs=1e-5)
    assert (info.sequences >= -1).all() and (info.sequences <= 1).all()
    assert info.plan_ms > 0


def test_planners_are_deterministic_under_a_seed():
    for name in ("rs", "cem", "rce"):
        a1, i1 = make_planner(name, DoubleIntegrator(), _Box(), seed=3).plan(START)
        a2, i2 = make_planner(name, DoubleIntegrator(), _Box(), seed=3).plan(START)
        a3, _ = make_planner(name, DoubleIntegrator(), _Box(), seed=4).plan(START)
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(i1.sequences, i2.sequences)
        assert not np.array_equal(a1, a3), name
        assert a1.shape == (2,) and a1.dtype == np.float64


def _chosen_score(planner, state) -> float:
    """The objective score the model gives to the planner's chosen sequence."""
    _, info = planner.plan(state)
    roll = rollout(planner.model, state, torch.as_tensor(info.chosen)[None])
    returns, costs = planner.objective.totals(roll.rewards, roll.costs)
    return float(planner.objective.score(returns, costs))


def test_cem_cost_falls_over_iterations_and_the_distribution_narrows():
    planner = CEM(DoubleIntegrator(), LOW, HIGH, horizon=15, n_samples=100, n_elites=10,
                  n_iterations=5, var_threshold=0.0, seed=0)
    _, info = planner.plan(START)
    elite = [step.elite_score for step in info.iterations]
    assert len(elite) == 5
    # The elites' cost (minus their score) falls: sampling noise allows small dips only.
    assert elite[-1] > elite[0] + 0.05, elite
    assert np.mean(elite[-2:]) > np.mean(elite[:2]), elite
    assert all(b >= a - 0.05 for a, b in zip(elite, elite[1:], strict=False)), elite
    stds = [step.std.mean() for step in info.iterations]
    assert stds[-1] < 0.5 * stds[0]
    assert info.iterations[0].mean.shape == info.iterations[0].std.shape == (15, 2)


def test_cem_beats_random_shooting_at_an_equal_budget():
    # 5 iterations x 100 samples against 500 uniform samples, over several states and seeds.
    wins, gaps = 0, []
    for seed in range(6):
        state = np.array([0.0, 0.3 * (seed % 3 - 1), 0.0, 0.0])
        cem = CEM(DoubleIntegrator(), LOW, HIGH, horizon=15, n_samples=100, n_elites=10,
                  n_iterations=5, var_threshold=0.0, return_mode="best", seed=seed)
        rs = RandomShooting(DoubleIntegrator(), LOW, HIGH, horizon=15, n_samples=500, seed=seed)
        gap = _chosen_score(cem, state) - _chosen_score(rs, state)
        gaps.append(gap)
        wins += gap > 0
    assert wins == 6 and np.mean(gaps) > 0.05, gaps


def test_cem_warm_start_shifts_the_previous_plan():
    planner = CEM(DoubleIntegrator(), LOW, HIGH, horizon=5, n_samples=50, n_elites=5, seed=0)
    _, info = planner.plan(START)
    mean, std = planner.initial_distribution()
    np.testing.assert_allclose(mean[:-1].numpy(), info.chosen[1:], rtol=1e-6)
    np.testing.assert_allclose(mean[-1].numpy(), 0.0)
    assert torch.allclose(std, torch.full((5, 2), 0.5))
    planner.reset()
    assert torch.equal(planner.initial_distribution()[0], torch.zeros(5, 2))


def test_truncated_sampling_stays_in_bounds_and_follows_the_gaussian():
    planner = CEM(DoubleIntegrator(), LOW, HIGH, horizon=4, n_samples=4000, seed=0)
    x = planner.sample(torch.full((4, 2), 0.2), torch.full((4, 2), 0.1))
    assert x.shape == (4000, 4, 2) and x.min() >= -1 and x.max() <= 1
    assert float(x.mean()) == pytest.approx(0.2, abs=0.01)
    assert float(x.std()) == pytest.approx(0.1, abs=0.01)
    edge = planner.sample(torch.full((4, 2), 0.95), torch.full((4, 2), 0.5))
    assert edge.max() <= 1 and (edge > 0.99).float().mean() < 0.1   # no pile-up at the bound


def _approaching_hazard():
    # Moving straight at the hazard: most sequences run into it; braking hard misses it.
    return np.array([0.0, 0.0, 0.5, 0.0])


def test_robust_cem_never_picks_an_unsafe_sequence_when_a_safe_one_exists():
    unsafe_picks_plain, checked = 0, 0
    for seed in range(20):
        robust = RobustCEM(DoubleIntegrator(), LOW, HIGH, horizon=8, n_samples=60,
                           n_elites=6, n_iterations=3, cost_threshold=0.0, seed=seed)
        _, info = robust.plan(_approaching_hazard())
        any_safe = any((step.costs <= 0).any() for step in info.iterations)
        if any_safe:
            checked += 1
            assert info.chosen_cost <= 0.0, seed
            roll = rollout(robust.model, _approaching_hazard(), torch.as_tensor(info.chosen)[None])
            assert float(roll.costs.sum()) == 0.0
        plain = CEM(DoubleIntegrator(), LOW, HIGH, horizon=8, n_samples=60, n_elites=6,
                    n_iterations=3, objective=Objective(cost_penalty=0.0),
                    return_mode="best", seed=seed)
        _, plain_info = plain.plan(_approaching_hazard())
        unsafe_picks_plain += plain_info.chosen_cost > 0
    assert checked >= 15
    assert unsafe_picks_plain >= 10     # without the rule, the reward pulls through the hazard


def test_robust_cem_takes_the_worst_member_of_an_ensemble():
    # d = 0.5: the members' mean lets one member predict a hazard step; the worst case does not.
    state = np.array([-0.1, 0.0, 0.5, 0.0])
    checked, unsafe_for_large_with_mean = 0, 0
    for seed in range(8):
        for worst_case in (True, False):
            robust = RobustCEM(TwoMemberEnsemble(), LOW, HIGH, horizon=8, n_samples=100,
                               n_elites=10, n_iterations=3, cost_threshold=0.5,
                               worst_case=worst_case, seed=seed)
            _, info = robust.plan(state)
            roll = rollout(robust.model, state, torch.as_tensor(info.chosen)[None])
            per_member = roll.costs.sum(-1)[:, 0]               # [E]
            if not worst_case:
                unsafe_for_large_with_mean += float(per_member[1]) > 0.5
                continue
            assert info.chosen_cost == pytest.approx(float(per_member.max()))
            if any(step.n_feasible for step in info.iterations):
                checked += 1
                assert float(per_member[1]) <= 0.5   # safe even for the large-disk member
    assert checked == 8
    assert unsafe_for_large_with_mean >= 4


def test_feasibility_falls_back_to_the_least_violating():
    obj = Objective(rule="feasibility", cost_threshold=1.0)
    returns = torch.tensor([5.0, 1.0, 3.0, 9.0])
    costs = torch.tensor([4.0, 0.5, 2.0, 3.0])
    assert obj.rank(returns, costs).tolist() == [1, 2, 3, 0]   # safe first, then by violation
    lowest = Objective(rule="lowest_cost")
    assert lowest.rank(torch.tensor([1.0, 2.0, 3.0]),
                       torch.tensor([0.0, 0.0, 1.0])).tolist() == [1, 0, 2]


def test_objective_penalty_and_discount():
    obj = Objective(discount=0.5, cost_penalty=2.0)
    rewards = torch.tensor([[[1.0, 1.0, 1.0]]])
    costs = torch.tensor([[[0.0, 1.0, 1.0]]])
    returns, total_costs = obj.totals(rewards, costs)
    assert float(returns) == pytest.approx(1.75)          # 1 + 0.5 + 0.25
    assert float(total_costs) == pytest.approx(2.0)       # costs are not discounted
    assert float(obj.score(returns, total_costs)) == pytest.approx(1.75 - 4.0)
    worst = Objective(worst_case=True).totals(torch.zeros(2, 1, 2),
                                              torch.tensor([[[0.0, 1.0]], [[1.0, 1.0]]]))
    assert float(worst[1]) == 2.0


class _Box:
    low = np.array(LOW)
    high = np.array(HIGH)


@pytest.mark.parametrize("kwargs, name", [
    ({"horizon": 0}, "horizon"),
    ({"n_samples": 0}, "n_samples"),
    ({"horizon": 2.5}, "horizon"),
    ({"n_elites": 200, "n_samples": 100}, "n_elites"),
    ({"alpha": 1.0}, "alpha"),
    ({"sampling": "uniform"}, "sampling"),
    ({"return_mode": "median"}, "return_mode"),
])
def test_bad_settings_name_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        CEM(DoubleIntegrator(), LOW, HIGH, **kwargs)


def test_bad_bounds_and_states_name_the_parameter():
    with pytest.raises(ValueError, match="action_low"):
        RandomShooting(DoubleIntegrator(), [-1.0], HIGH)
    with pytest.raises(ValueError, match="action_low, action_high"):
        RandomShooting(DoubleIntegrator(), HIGH, LOW)

    class ThreeD:
        low, high = -np.ones(3), np.ones(3)

    with pytest.raises(ValueError, match="action_low"):
        make_planner("rs", DoubleIntegrator(), ThreeD(), horizon=3)
    planner = RandomShooting(DoubleIntegrator(), LOW, HIGH)
    with pytest.raises(ValueError, match="action_high"):
        planner.check_action_space(type("B", (), {"low": np.array(LOW),
                                                  "high": np.array([1.0, 0.5])})())
    with pytest.raises(ValueError, match="state"):
        planner.plan(np.zeros(3))
    with pytest.raises(ValueError, match="state"):
        planner.plan(np.array([np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="planner"):
        make_planner("mppi", DoubleIntegrator(), _Box())
    with pytest.raises(ValueError, match="model"):
        RandomShooting(object(), LOW, HIGH)
    with pytest.raises(ValueError, match="rule"):
        Objective(rule="max")
    with pytest.raises(ValueError, match="discount"):
        Objective(discount=0.0)
