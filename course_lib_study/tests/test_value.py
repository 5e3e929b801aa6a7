"""The value past the horizon (`course_lib_study.value`; thesis 4.2): its targets, its
fit, and how a planner uses it. Each test can fail: the sums are checked against
hand-computed numbers, the fit against a value known in closed form, and the planner on a
model where the horizon alone picks the wrong plan."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from gymnasium.spaces import Box

from course_lib.mpc.loop import train
from course_lib.planners import CEM, Objective, RandomShooting
from course_lib.protocols import Prediction
from course_lib_study import StudyConfig, StudyModel, make_config
from course_lib_study.model import StudyModelConfig
from course_lib_study.value import (
    ValueFunction,
    discounted_to_go,
    value_features,
    with_terminal,
)


def study(**settings) -> StudyConfig:
    return StudyConfig().replace(**settings)


def test_discounted_sums_stay_inside_each_episode():
    values = np.array([1.0, 0.0, 2.0, 5.0, 1.0])
    episodes = np.array([0, 0, 0, 1, 1])
    got = discounted_to_go(values, episodes, 0.5)
    # episode 0: 1 + 0.5 * (0 + 0.5 * 2) = 1.5; then 1.0; then 2.0. Episode 1: 5.5, 1.0
    assert np.allclose(got, [1.5, 1.0, 2.0, 5.5, 1.0])
    tails = np.array([9.0, 9.0, 4.0, 9.0, 2.0])  # only the entries at episode ends count
    got = discounted_to_go(values, episodes, 0.5, tails)
    assert np.allclose(got, [1.5 + 0.125 * 4, 1.0 + 0.25 * 4, 2.0 + 0.5 * 4, 5.5 + 0.25 * 2,
                             1.0 + 0.5 * 2])
    with pytest.raises(ValueError, match="discount: got 1.0, expected a number in"):
        discounted_to_go(values, episodes, 1.0)
    with pytest.raises(ValueError, match="values, episodes: got shapes"):
        discounted_to_go(values, episodes[:3], 0.5)


def _constant_state_episodes(n_episodes=60, steps=80, gamma=0.9, seed=0):
    """Each episode sits at one state x in [0, 1]^2 and earns r = x_0 per step, so the
    discounted reward-to-go is x_0 / (1 - gamma) away from the episode's end, and the
    cost-to-go (cost 1 per step where x_1 > 0.5) is 1 / (1 - gamma) there, else 0."""
    rng = np.random.default_rng(seed)
    xs = rng.uniform(0, 1, (n_episodes, 2)).astype(np.float32)
    states = np.repeat(xs, steps, axis=0)
    rewards = states[:, 0].copy()
    costs = (states[:, 1] > 0.5).astype(np.float32)
    episodes = np.repeat(np.arange(n_episodes), steps)
    return states, rewards, costs, states.copy(), episodes


def test_the_value_learns_a_known_reward_and_cost_to_go():
    gamma = 0.9
    data = _constant_state_episodes(gamma=gamma)
    value = ValueFunction(2, discount=gamma, hidden_sizes=(32, 32), seed=0)
    scores = value.fit(*data, epochs=40)
    assert scores["r2_reward"] > 0.95 and scores["r2_cost"] > 0.8, scores
    probe = torch.tensor([[0.2, 0.1], [0.8, 0.9]])
    v_r, v_c = value(probe)
    assert np.allclose(v_r.numpy(), [0.2 / (1 - gamma), 0.8 / (1 - gamma)], atol=0.6), v_r
    assert v_c[0] < 2.0 < 8.0 < v_c[1], v_c
    # the same seed and data give the same value
    again = ValueFunction(2, discount=gamma, hidden_sizes=(32, 32), seed=0)
    again.fit(*data, epochs=40)
    assert torch.equal(again(probe)[0], v_r)


def test_round_one_leaves_out_the_sums_the_time_limit_cut_short():
    gamma = 0.9
    states, rewards, costs, next_states, episodes = _constant_state_episodes(gamma=gamma)
    value = ValueFunction(2, discount=gamma, hidden_sizes=(32, 32), seed=0)
    scores = value.fit(states, rewards, costs, next_states, episodes, epochs=5)
    kept = 60 * (80 - 10)  # 1 / (1 - 0.9) = 10 rows at each episode's end are left out
    assert scores["n_train"] + scores["n_test"] == kept
    bootstrapped = value.fit(states, rewards, costs, next_states, episodes, epochs=5, rounds=2)
    assert bootstrapped["n_train"] + bootstrapped["n_test"] == len(rewards)


def test_value_settings_are_checked():
    with pytest.raises(ValueError, match="value_discount: got 1.5, expected a number in"):
        ValueFunction(2, discount=1.5)
    data = _constant_state_episodes(n_episodes=1)
    with pytest.raises(ValueError, match="episodes: got one episode"):
        ValueFunction(2).fit(*data)
    with pytest.raises(ValueError, match=r"states, next_states: got shapes \(80, 2\)"):
        ValueFunction(3).fit(*_constant_state_episodes(n_episodes=1))
    with pytest.raises(ValueError, match="value_weight: got -1, expected a number >= 0"):
        study(value_weight=-1)
    with pytest.raises(ValueError, match="value_discount: got 1.0, expected a number in"):
        study(value_discount=1.0)
    with pytest.raises(ValueError, match="cost_to_go_weight: got 'x'"):
        study(cost_to_go_weight="x")


def _terminal(value, discount=0.5, **weights):
    """The derived reward and cost of a planner with a terminal ``value``."""
    return with_terminal(value, study(discount=discount, **weights))


def test_the_planner_adds_the_weighted_terminal_values():
    rewards = torch.ones(1, 2, 3)
    costs = torch.zeros(1, 2, 3)
    states = torch.zeros(1, 2, 4, 1)
    states[0, :, -1, 0] = torch.tensor([0.0, 1.0])   # the plans' last predicted states

    def value(s):  # V_r 1 and 4, V_c 2 and -1 at the two last states
        x = s[..., 0]
        return 1.0 + 3.0 * x, 2.0 - 3.0 * x

    obj = Objective(discount=0.5)
    plain_r, plain_c = _terminal(value)                   # weights 0: the thesis's J
    assert torch.equal(obj.totals(plain_r(None, states, rewards), costs)[0],
                       obj.totals(rewards, costs)[0])
    assert torch.equal(plain_c(None, states, costs), costs)
    reward, cost = _terminal(value, value_weight=2.0, cost_to_go_weight=3.0)
    returns, total_costs = obj.totals(reward(None, states, rewards), cost(None, states, costs))
    base = 1 + 0.5 + 0.25
    assert torch.allclose(returns, torch.tensor([base + 2 * 0.125 * 1, base + 2 * 0.125 * 4]))
    assert torch.allclose(total_costs, torch.tensor([3 * 2.0, 0.0]))  # V_c clipped at 0
    # a negative predicted cost on the last step does not cancel part of the cost-to-go
    negative = costs.clone()
    negative[..., -1] = -0.5
    assert torch.allclose(obj.totals(rewards, cost(None, states, negative))[1],
                          torch.tensor([3 * 2.0, 0.0]))
    with pytest.raises(ValueError, match="value: got int, expected a callable"):
        _terminal(3, value_weight=1.0)


def test_the_terminal_value_is_read_once_per_rollout():
    calls = []

    def value(s):
        calls.append(s.shape)
        return s[..., 0], s[..., 0]

    reward, cost = _terminal(value, value_weight=1.0, cost_to_go_weight=1.0)
    rewards, states = torch.zeros(1, 2, 3), torch.zeros(1, 2, 4, 1)
    reward(None, states, rewards), cost(None, states, rewards)
    assert len(calls) == 1                        # the reward and the cost share it
    reward(None, states.clone(), rewards)
    assert len(calls) == 2                        # a new rollout reads it again


class Corridor:
    """x on a line; the action moves it by a (|a| <= 1). Reward -1 per step while the car
    is between 0.5 and 3.5 (a detour that costs reward now), 0 elsewhere. A planner that
    sees only 2 steps stays at 0; the goal beyond the detour exists only in the value."""

    state_dim, action_dim, n_members = 1, 1, 1
    device = torch.device("cpu")

    def predict(self, states, actions):
        x = states + actions.clamp(-1, 1)
        inside = ((x[..., 0] > 0.5) & (x[..., 0] < 3.5)).float()
        return Prediction(x, -inside, torch.zeros_like(inside))


def corridor_value(states):
    """The value the data would teach: 10 past x = 2 (the way on is open), else 0."""
    v = 10.0 * (states[..., 0] >= 1.5).float()
    return v, torch.zeros_like(v)


@pytest.mark.parametrize("planner_cls", [RandomShooting, CEM])
def test_a_terminal_value_takes_the_planner_through_a_detour(planner_cls):
    kwargs = {"horizon": 2, "n_samples": 200, "seed": 0}
    if planner_cls is CEM:
        kwargs.update(n_elites=5, n_iterations=5)
    myopic = planner_cls(Corridor(), [-1.0], [1.0], objective=Objective(), **kwargs)
    a, _ = myopic.plan(np.zeros(1))
    assert a[0] < 0.5  # within 2 steps every move right only costs
    reward, cost = _terminal(corridor_value, discount=1.0)
    ignored = planner_cls(Corridor(), [-1.0], [1.0], objective=Objective(), reward_fn=reward,
                          cost_fn=cost, **kwargs)
    assert np.allclose(ignored.plan(np.zeros(1))[0], a)  # weight 0: the value is not read
    reward, cost = _terminal(corridor_value, discount=1.0, value_weight=1.0)
    seeing = planner_cls(Corridor(), [-1.0], [1.0], objective=Objective(), reward_fn=reward,
                         cost_fn=cost, **kwargs)
    a, info = seeing.plan(np.zeros(1))
    assert a[0] > 0.5, a  # it pays 2 now for the 10 beyond the horizon


def test_the_value_is_saved_with_the_model_and_wired_into_the_agent(tmp_path):
    model = StudyModel(2, 1, StudyModelConfig(hidden_sizes=(8,), device="cpu"))
    value = ValueFunction(2, discount=0.9, hidden_sizes=(16,), seed=3)
    value.fit(*_constant_state_episodes(n_episodes=10, steps=20), epochs=2)
    model.value = value
    model.save(tmp_path / "m.pt")
    loaded = StudyModel.load(tmp_path / "m.pt", device="cpu")
    probe = torch.rand(5, 2)
    assert loaded.value is not None and loaded.value.discount == 0.9
    assert all(torch.equal(x, y) for x, y in zip(loaded.value(probe), value(probe), strict=True))
    bare = StudyModel(2, 1, StudyModelConfig(hidden_sizes=(8,), device="cpu"))
    bare.save(tmp_path / "bare.pt")
    assert StudyModel.load(tmp_path / "bare.pt", device="cpu").value is None
    env = SimpleNamespace(action_space=Box(-1.0, 1.0, (1,)))
    cfg = study(planner="cem", samples=20, elites=5)
    plain = cfg.make_agent(loaded, env).planner
    assert plain.reward_fn is None and plain.cost_fn is None  # weight 0: not wired
    wired = cfg.replace(value_weight=1.0).make_agent(loaded, env).planner
    states = torch.rand(1, 3, 4, 2)
    rewards = torch.zeros(1, 3, 3)
    expected = rewards.clone()
    expected[..., -1] = loaded.value(states[..., -1, :])[0]   # w_r gamma V_r, both 1
    assert torch.equal(wired.reward_fn(None, states, rewards), expected)
    no_value = cfg.replace(value_weight=1.0).make_agent(bare, env).planner
    assert no_value.reward_fn is None and no_value.cost_fn is None


def test_the_loop_fits_a_value_on_the_mpc_episodes_only(tmp_path):
    cfg = make_config("fast", mode="ci", env_id="course_lib/PointMass-v0", planner="cem",
                      elites=10, iterations=2, episodes_per_iteration=3, value_weight=1.0,
                      cost_to_go_weight=1.0, value_discount=0.9, progress=False,
                      verbose=False, threads=1)
    train(cfg, out=tmp_path / "run")
    curves = tmp_path / "run" / "curves"
    assert not (curves / "value_001.json").exists()  # iteration 1 has random data only
    scores = json.loads((curves / "value_002.json").read_text())
    assert scores["n_train"] + scores["n_test"] > 0
    first = StudyModel.load(tmp_path / "run" / "checkpoints" / "iter_001.pt", device="cpu")
    second = StudyModel.load(tmp_path / "run" / "checkpoints" / "iter_002.pt", device="cpu")
    assert first.value is None and second.value is not None


def test_a_value_of_chosen_features_reads_only_them():
    rng = np.random.default_rng(0)
    states = rng.normal(size=(400, 5)).astype(np.float32)
    episodes = np.repeat(np.arange(8), 50)
    rewards = states[:, 2].astype(np.float64)  # only entry 2 matters
    value = ValueFunction(5, discount=0.5, features=[2], seed=0)
    value.fit(states, rewards, np.zeros(400), states, episodes, epochs=30)
    probe = torch.as_tensor(states[:4])
    shaken = probe.clone()
    shaken[:, [0, 1, 3, 4]] = 9.0  # the other entries do not reach the value
    assert torch.equal(value(probe)[0], value(shaken)[0])
    assert value.settings()["features"] == [2]
    again = ValueFunction(**value.settings())
    assert again.features == (2,) and again.nets[0].in_dim == 1
    with pytest.raises(ValueError, match="value_features: got indices \\[7\\]"):
        ValueFunction(5, features=[7])
    with pytest.raises(ValueError, match="value_features: got 3.5"):
        study(value_features=3.5)
    cfg = study(env_id="course_lib/SafeCarGoal1-v0", value_features="goal_lidar")
    assert value_features(cfg) == list(range(24, 40))
    with pytest.raises(ValueError, match="value_features: got 'sonar'"):
        value_features(cfg.replace(value_features="sonar"))
    assert value_features(study()) is None
