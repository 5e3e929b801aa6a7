"""The study's model levers (`StudyModel`, `StudyModelConfig`, its fit), each checked to
do what it says: near-miss cost labels, repeated on-policy rows, separate reward and cost
networks, a cost that reads the next state (with lidar rotations and a planning margin),
a cost that reads chosen state entries, and the episode split that exposes memorising."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from course_lib.envs.point_mass import PointMassEnv
from course_lib.lessons import tagged_episodes
from course_lib.models import ReplayBuffer
from course_lib.models.data import split_by_episode
from course_lib.models.training import as_transitions
from course_lib_study import StudyConfig
from course_lib_study.model import SplitNet, StudyModel, StudyModelConfig
from course_lib_study.training import near_miss_costs, onpolicy_rows, rotated


def study(**settings) -> StudyConfig:
    """A `StudyConfig` with settings given by flat name."""
    return StudyConfig().replace(**settings)


# ------------------------------------------------------------------ near-miss labels
def test_near_miss_labels_look_ahead_within_the_episode_only():
    costs = np.array([0, 0, 0, 1, 0, 0, 0, 0, 1], np.float32)
    episodes = np.array([0, 0, 0, 0, 0, 0, 1, 1, 1])
    assert np.array_equal(near_miss_costs(costs, episodes, 0), costs)
    got = near_miss_costs(costs, episodes, 2)
    # row t sees t..t+2 of its own episode; episode 0's end does not see episode 1's cost
    assert got.tolist() == [0, 1, 1, 1, 0, 0, 1, 1, 1]
    assert near_miss_costs(costs, episodes, 20).tolist() == [1, 1, 1, 1, 0, 0, 1, 1, 1]


def test_near_miss_labels_keep_the_largest_cost_not_the_sum():
    costs = np.array([0, 2, 3, 0], np.float32)
    assert near_miss_costs(costs, np.zeros(4, int), 1).tolist() == [2, 3, 3, 0]


def test_onpolicy_rows_repeat_only_the_mpc_rows():
    train_idx = np.array([0, 1, 2, 3])
    iterations = np.array([1, 1, 2, 3])
    assert onpolicy_rows(train_idx, iterations, 1).tolist() == [0, 1, 2, 3]
    assert sorted(onpolicy_rows(train_idx, iterations, 3).tolist()) == [0, 1, 2, 2, 2, 3, 3, 3]


def _hazard_data(n_episodes=40, steps=40, seed=0):
    """Point-mass random walks started around the hazard; cost inside it."""
    env = PointMassEnv(max_episode_steps=steps, terminate_on_goal=False)
    rng = np.random.default_rng(seed)
    buf = ReplayBuffer(4, 2, capacity=n_episodes * steps)
    centre, radius = env.hazard_positions[0], env.hazard_radii[0]
    for e in range(n_episodes):
        env.reset(seed=seed + e)
        s = np.concatenate([centre + rng.uniform(-2.5, 2.5, 2) * radius, [0.0, 0.0]])
        env.set_state(s)
        rows = {k: [] for k in ("states", "actions", "next_states", "rewards", "costs")}
        for _ in range(steps):
            a = rng.uniform(-1, 1, 2)
            s1, r, c, term, trunc, _ = env.step(a)
            for k, v in zip(rows, (s, a, s1, r, c), strict=True):
                rows[k].append(v)
            s = s1
            if term or trunc:
                break
        buf.add_episode(**{k: np.asarray(v) for k, v in rows.items()}, iteration=1 + e % 2)
    return buf


def test_fit_with_a_cost_lookahead_learns_the_widened_label():
    buf = _hazard_data()
    t = buf.arrays()
    cfg = StudyModelConfig(hidden_sizes=(32, 32), lr=3e-3, epochs=3, cost_head="classifier",
                           cost_lookahead=5, device="cpu", seed=0)
    model = StudyModel(4, 2, cfg)
    curve = model.fit(buf, progress=False)
    widened = near_miss_costs(t.costs, t.episodes, 5)
    assert (widened > 0).sum() > (t.costs > 0).sum()  # the label really is wider
    # the test split's unsafe count is that of the widened label
    assert curve.n_unsafe_test > 0
    with pytest.raises(ValueError, match="cost_lookahead: got -1"):
        StudyModelConfig(cost_lookahead=-1)
    with pytest.raises(ValueError, match="onpolicy_repeat: got 0"):
        StudyModelConfig(onpolicy_repeat=0)


def test_onpolicy_repeat_grows_the_training_split_by_the_mpc_rows():
    buf = _hazard_data(n_episodes=6, steps=20)   # every other episode is "iteration 2"
    curves = {repeat: StudyModel(4, 2, StudyModelConfig(hidden_sizes=(8,), epochs=1,
                                                        onpolicy_repeat=repeat,
                                                        device="cpu")).fit(buf, progress=False)
              for repeat in (1, 3)}
    once, thrice = curves[1], curves[3]
    assert once.n_test == thrice.n_test                 # the test split is not repeated
    assert once.n_train < thrice.n_train < 3 * once.n_train


# ------------------------------------------------------------------ separate networks
@pytest.mark.parametrize("members", [1, 3])
@pytest.mark.parametrize("reward,cost", [(True, False), (False, True), (True, True)])
def test_separate_heads_own_their_columns(members, reward, cost):
    cfg = StudyModelConfig(hidden_sizes=(16,), separate_reward=reward, separate_cost=cost,
                           ensemble_size=members, device="cpu")
    model = StudyModel(4, 2, cfg)
    assert isinstance(model.net, SplitNet)
    x = torch.randn(5, 6)
    before = model.net(x)
    assert before.shape[-1] == 4 + 2
    # perturbing a separate network changes its own column and nothing else
    for net, col in ((model.net.reward, 4), (model.net.cost, 5)):
        if net is None:
            continue
        with torch.no_grad():
            for p in net.parameters():
                p.add_(1.0)
        after = model.net(x)
        changed = (after - before).abs().amax(dim=tuple(range(after.dim() - 1))) > 0
        assert changed.tolist() == [c == col for c in range(6)]
        before = after
    # a member of an ensemble with separate heads predicts like the ensemble's row e
    if members > 1:
        s, a = torch.randn(7, 4), torch.randn(7, 2)
        full = model.predict(s, a)
        one = model.member(1).predict(s, a)
        assert torch.allclose(full.costs[1], one.costs, atol=1e-6)


def test_separate_heads_survive_save_and_load(tmp_path):
    cfg = StudyModelConfig(hidden_sizes=(16,), separate_reward=True, separate_cost=True,
                           device="cpu")
    model = StudyModel(4, 2, cfg)
    model.fit(_hazard_data(n_episodes=4, steps=20), epochs=1, progress=False)
    model.save(tmp_path / "m.pt")
    back = StudyModel.load(tmp_path / "m.pt", device="cpu")
    s, a = torch.randn(9, 4), torch.randn(9, 2)
    assert all(torch.equal(x, y) for x, y in zip(model.predict(s, a), back.predict(s, a),
                                                  strict=True))


def test_a_separate_cost_network_learns_the_cost_the_shared_one_underfits():
    """The shared net weighs the cost as 1 of S + 2 targets; its own net learns it fully.

    Same data, epochs and seed; the cost target's held-out loss must drop clearly."""
    buf = _hazard_data(n_episodes=60)
    losses = {}
    for separate in (False, True):
        cfg = StudyModelConfig(hidden_sizes=(32, 32), lr=3e-3, epochs=4,
                               cost_head="classifier", separate_cost=separate, device="cpu",
                               seed=0)
        curve = StudyModel(4, 2, cfg).fit(buf, progress=False)
        losses[separate] = curve.test_cost[-1]
    assert losses[True] < 0.8 * losses[False], losses


# ------------------------------------------------------------------ the next-state cost
def _lidar_data(n=3000, bins=8, seed=0, hot=range(4)):
    """States of 2 entries plus an 8-bin 'lidar'; the cost is 1 when the next state's
    largest bin exceeds 0.8. Hazards are close only in the bins ``hot``."""
    rng = np.random.default_rng(seed)
    s = np.concatenate([rng.normal(size=(n, 2)), rng.uniform(0, 0.6, (n, bins))], 1)
    s1 = s.copy()
    s1[:, :2] += 0.1 * rng.normal(size=(n, 2))
    near = rng.random(n) < 0.3
    which = rng.choice(list(hot), size=n)
    s1[near, 2 + which[near]] = rng.uniform(0.7, 1.0, near.sum())
    cost = (s1[:, 2:].max(1) > 0.8).astype(np.float32)
    a = rng.uniform(-1, 1, (n, 2))
    return tuple(x.astype(np.float32) for x in (s, a, s1, np.zeros(n), cost))


def test_rotated_rolls_each_row():
    x = torch.arange(8.0).reshape(2, 4)
    g = torch.Generator().manual_seed(0)
    out = rotated(x, g)
    for row, orig in zip(out, x, strict=True):
        shift = int(row[0].item()) - int(orig[0].item())
        assert torch.equal(row, torch.roll(orig, -shift))


@pytest.mark.parametrize("rotations", [False, True])
def test_next_state_cost_reads_the_predicted_next_state(rotations):
    cfg = StudyModelConfig(hidden_sizes=(16,), cost_head="classifier", cost_input="next_state",
                           cost_features=tuple(range(2, 10)), cost_rotations=rotations,
                           device="cpu")
    model = StudyModel(10, 2, cfg)
    model.fit(_lidar_data(n=300), epochs=1, progress=False)
    s, a = torch.rand(5, 10), torch.rand(5, 2)
    pred = model.predict(s, a)
    z = model.cost_net(model.cost_inputs(pred.next_states))[..., 0]
    assert torch.allclose(pred.costs, torch.sigmoid(z))


def test_cost_rotations_teach_every_bin_what_a_few_bins_saw():
    """Unsafe samples only in bins 0-3 during training; tested on hazards in bins 4-7.
    Without rotations g has never seen those bins fire; with them it has."""
    train_data = _lidar_data(seed=0, hot=range(4))
    s, a, s1, _, c = _lidar_data(n=2000, seed=1, hot=range(4, 8))
    recall = {}
    for rotations in (False, True):
        cfg = StudyModelConfig(hidden_sizes=(32, 32), lr=3e-3, epochs=15,
                               cost_head="classifier", cost_input="next_state",
                               cost_features=tuple(range(2, 10)), cost_rotations=rotations,
                               device="cpu", seed=0)
        model = StudyModel(10, 2, cfg)
        model.fit(train_data, progress=False)
        with torch.no_grad():
            g = torch.sigmoid(model.cost_net(model.cost_inputs(torch.from_numpy(s1))))[:, 0]
        recall[rotations] = float((g[torch.from_numpy(c) > 0] > 0.5).float().mean())
    assert recall[True] > 0.8 and recall[False] < 0.5, recall


def test_next_state_cost_settings_are_checked():
    with pytest.raises(ValueError, match="cost_input: got 'future'"):
        StudyModelConfig(cost_input="future")
    with pytest.raises(ValueError, match="cost_features: only used with cost_input"):
        StudyModelConfig(cost_features=(1, 2))
    with pytest.raises(ValueError, match="cost_rotations: needs cost_features"):
        StudyModelConfig(cost_input="next_state", cost_rotations=True)
    with pytest.raises(ValueError, match="cost_features: got index 12"):
        StudyModel(10, 2, StudyModelConfig(cost_input="next_state", cost_features=(1, 12)))
    with pytest.raises(ValueError, match="cost_features: got 'hazard_lidar', expected"):
        study(cost_input="next_state", cost_features="hazard_lidar").model_config(
            {"hazards_lidar": slice(40, 56)})
    cfg = study(cost_input="next_state", cost_features="hazards_lidar", cost_rotations=True)
    assert cfg.model_config({"hazards_lidar": slice(40, 56)}).cost_features == tuple(
        range(40, 56))
    with pytest.raises(ValueError, match="observation parts \\['position', 'velocity'\\]"):
        cfg.make_model(4, 2, PointMassEnv())
    with pytest.raises(ValueError, match="has no obs_layout"):
        cfg.make_model(4, 2, object())
    # the run's settings refuse what the model would refuse, before any data is collected
    with pytest.raises(ValueError, match="cost_rotations: needs cost_features"):
        study(cost_input="next_state", cost_rotations=True)
    with pytest.raises(ValueError, match="cost_features: only used with cost_input"):
        study(cost_features="hazards_lidar")


def test_next_state_cost_survives_save_and_load(tmp_path):
    cfg = StudyModelConfig(hidden_sizes=(16,), cost_head="classifier", cost_input="next_state",
                           cost_features=tuple(range(2, 10)), cost_rotations=True,
                           ensemble_size=2, device="cpu")
    model = StudyModel(10, 2, cfg)
    model.fit(_lidar_data(n=300), epochs=1, progress=False)
    model.save(tmp_path / "m.pt")
    back = StudyModel.load(tmp_path / "m.pt", device="cpu")
    s, a = torch.rand(6, 10), torch.rand(6, 2)
    assert torch.equal(model.predict(s, a).costs, back.predict(s, a).costs)
    assert torch.allclose(model.member(1).predict(s, a).costs, model.predict(s, a).costs[1],
                          atol=1e-6)


def test_cost_margin_inflates_the_hazards_the_planner_sees():
    """cost_margin: a planning copy of a next-state cost model judges every predicted
    reading as if it were ``margin`` higher; the model itself, and fitting, are untouched."""
    from gymnasium.spaces import Box

    rng = np.random.default_rng(0)
    n = 4000
    s = rng.uniform(0, 1, (n, 3)).astype(np.float32)
    a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
    s1 = s.copy()  # the state does not move; the cost is "entry 2 above 0.8"
    c = (s1[:, 2] > 0.8).astype(np.float32)
    buf = ReplayBuffer(3, 1, capacity=n)
    buf.add_episode(s, a, s1, np.zeros(n, np.float32), c, np.zeros(n, bool), iteration=1)
    model = StudyModel(3, 1, StudyModelConfig(hidden_sizes=(32, 32), epochs=30, lr=3e-3,
                                              cost_input="next_state", cost_features=(2,),
                                              cost_head="classifier", separate_reward=True,
                                              seed=0, device="cpu"))
    model.fit(buf, progress=False)
    probe = np.array([[0.5, 0.5, 0.75]], np.float32)  # just outside the costly region
    _, _, plain = model.predict_numpy(probe, [[0.0]])
    wide = model.with_cost_margin(0.1)
    _, _, inflated = wide.predict_numpy(probe, [[0.0]])
    assert plain[0] < 0.5 < inflated[0], (plain, inflated)
    assert model.cost_margin == 0.0 and wide.net is model.net  # a copy sharing the weights
    again, _, _ = wide.predict_numpy(probe, [[0.0]])
    assert np.allclose(again, model.predict_numpy(probe, [[0.0]])[0])  # states unchanged

    class Env:  # what make_agent reads of an env here
        action_space = Box(-1.0, 1.0, (1,))

    cfg = study(cost_input="next_state", cost_features=[2], separate_reward=True,
                cost_head="classifier", planner="cem", samples=20, elites=5)
    assert cfg.replace(cost_margin=0.1).make_agent(model, Env()).planner.model.cost_margin \
        == 0.1
    assert cfg.make_agent(model, Env()).planner.model is model  # no margin, no copy
    with pytest.raises(ValueError, match="cost_margin: got -0.1, expected a number >= 0"):
        model.with_cost_margin(-0.1)
    plain_model = StudyModel(3, 1, StudyModelConfig(hidden_sizes=(8,), device="cpu"))
    with pytest.raises(ValueError, match="needs a next-state cost net"):
        plain_model.with_cost_margin(0.1)
    with pytest.raises(ValueError, match="cost_margin: got 0.1, but it needs"):
        study(cost_margin=0.1)
    with pytest.raises(ValueError, match="cost_margin: got 'x', expected a number"):
        study(cost_margin="x")


# ------------------------------------------------------------------ memorising episodes
def _tagged_model(seed, **levers):
    return StudyModel(9, 2, StudyModelConfig(hidden_sizes=(32, 32), lr=3e-3, epochs=10,
                                             cost_head="classifier", device="cpu", seed=seed,
                                             **levers))


def test_split_by_episode_keeps_episodes_whole():
    episodes = np.repeat(np.arange(10), 7)
    train_idx, test_idx = split_by_episode(episodes, 0.2, seed=3)
    assert set(episodes[train_idx]).isdisjoint(episodes[test_idx])
    assert len(set(episodes[test_idx])) == 2 and len(train_idx) + len(test_idx) == 70
    again = split_by_episode(episodes, 0.2, seed=3)
    assert np.array_equal(again[1], test_idx)
    with pytest.raises(ValueError, match="episodes: got 1 distinct"):
        split_by_episode(np.zeros(5), 0.2)
    with pytest.raises(ValueError, match="test_split: got 'steps'"):
        StudyModelConfig(test_split="steps")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_row_split_hides_what_an_episode_split_shows(seed):
    """The thesis's random 80/20 row split puts near copies of every test row into
    training: a cost net that memorised the episodes scores almost perfectly on it, and
    about half as well once whole episodes are held out."""
    data = tagged_episodes(seed=seed)
    rows = _tagged_model(seed, separate_cost=True).fit(data, progress=False)
    whole = _tagged_model(seed, separate_cost=True, test_split="episodes").fit(
        data, progress=False)
    assert rows.cost_recall[-1] > 0.95 and whole.cost_recall[-1] < 0.75, (
        rows.cost_recall[-1], whole.cost_recall[-1])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_cost_net_on_chosen_features_cannot_memorise_episodes(seed):
    """On new episodes (new tags) the own cost net on all of (s, a) misses many hazards;
    h(proximity, a) reads no tag and finds them all."""
    train_data = tagged_episodes(seed=seed)
    test = as_transitions(tagged_episodes(seed=100 + seed))
    unsafe = test.costs > 0
    recall = {}
    for name, levers in (("all", {"separate_cost": True}),
                         ("features", {"cost_input": "state_features", "cost_features": (8,)})):
        model = _tagged_model(seed, **levers)
        model.fit(train_data, progress=False)
        _, _, p = model.predict_numpy(test.states, test.actions)
        recall[name] = float((p[unsafe] > 0.5).mean())
    assert recall["features"] > 0.95 and recall["all"] < 0.8, recall


def test_state_features_cost_reads_only_its_entries_and_the_action(tmp_path):
    cfg = StudyModelConfig(hidden_sizes=(16,), cost_head="classifier",
                           cost_input="state_features", cost_features=(8,), device="cpu")
    model = StudyModel(9, 2, cfg)
    model.fit(tagged_episodes(n_episodes=4, steps=50), epochs=1, progress=False)
    s, a = torch.rand(5, 9), torch.rand(5, 2)
    moved = s.clone()
    moved[:, :8] += 3.0  # another place, the same proximity
    assert torch.equal(model.predict(s, a).costs, model.predict(moved, a).costs)
    assert not torch.equal(model.predict(s, a).costs, model.predict(s, a + 0.5).costs)
    model.save(tmp_path / "m.pt")
    back = StudyModel.load(tmp_path / "m.pt", device="cpu")
    assert torch.equal(model.predict(s, a).costs, back.predict(s, a).costs)


def test_state_features_settings_are_checked():
    with pytest.raises(ValueError, match="cost_features: cost_input='state_features' needs"):
        StudyModelConfig(cost_input="state_features")
    with pytest.raises(ValueError, match="cost_rotations: only with cost_input='next_state'"):
        StudyModelConfig(cost_input="state_features", cost_features=(1, 2),
                         cost_rotations=True)
    layout = {"hazards_lidar": slice(40, 56), "gyro": slice(6, 9)}
    cfg = study(cost_input="state_features", cost_features="hazards_lidar,gyro")
    assert cfg.model_config(layout).cost_features == tuple(range(40, 56)) + (6, 7, 8)
    cfg = study(cost_input="state_features", cost_features=["gyro"])
    assert cfg.model_config(layout).cost_features == (6, 7, 8)
    with pytest.raises(ValueError, match="cost_features: got 'gyro,lidar', expected"):
        study(cost_input="state_features", cost_features="gyro,lidar").model_config(layout)
    # ... and a run's settings refuse the model's refusals when they are made
    with pytest.raises(ValueError, match="cost_features: cost_input='state_features' needs"):
        study(cost_input="state_features")
