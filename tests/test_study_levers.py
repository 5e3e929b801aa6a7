"""The levers of the Goal1 study (issue 10) as library options, each checked to do what it
says: separate reward / cost networks, near-miss cost labels, on-policy oversampling, the
ensemble-disagreement penalty and the shield inside the learning loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from course_lib.envs.point_mass import PointMassEnv
from course_lib.lessons import tagged_episodes
from course_lib.models import DynamicsModel, ModelConfig, ReplayBuffer
from course_lib.models.data import split_by_episode
from course_lib.models.network import SplitNet
from course_lib.models.training import as_transitions, near_miss_costs, onpolicy_rows, rotated
from course_lib.mpc import RunConfig
from course_lib.mpc.config import make_config
from course_lib.mpc.loop import shielded, train
from course_lib.mpc.runfolder import RunFolder
from course_lib.planners import Objective
from course_lib.safety import Shield, ShieldedAgent, SimulatorSource, grid_candidates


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
    cfg = ModelConfig(hidden_sizes=(32, 32), lr=3e-3, epochs=3, cost_head="classifier",
                      cost_lookahead=5, device="cpu", seed=0)
    model = DynamicsModel(4, 2, cfg)
    curve = model.fit(buf, progress=False)
    widened = near_miss_costs(t.costs, t.episodes, 5)
    assert (widened > 0).sum() > (t.costs > 0).sum()  # the label really is wider
    # the test split's unsafe count is that of the widened label
    assert curve.n_unsafe_test > 0
    with pytest.raises(ValueError, match="cost_lookahead: got -1"):
        ModelConfig(cost_lookahead=-1)
    with pytest.raises(ValueError, match="onpolicy_repeat: got 0"):
        ModelConfig(onpolicy_repeat=0)


# ------------------------------------------------------------------ separate networks
@pytest.mark.parametrize("members", [1, 3])
@pytest.mark.parametrize("reward,cost", [(True, False), (False, True), (True, True)])
def test_separate_heads_own_their_columns(members, reward, cost):
    cfg = ModelConfig(hidden_sizes=(16,), separate_reward=reward, separate_cost=cost,
                      ensemble_size=members, device="cpu")
    model = DynamicsModel(4, 2, cfg)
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
    cfg = ModelConfig(hidden_sizes=(16,), separate_reward=True, separate_cost=True,
                      device="cpu")
    model = DynamicsModel(4, 2, cfg)
    model.fit(_hazard_data(n_episodes=4, steps=20), epochs=1, progress=False)
    model.save(tmp_path / "m.pt")
    back = DynamicsModel.load(tmp_path / "m.pt", device="cpu")
    s, a = torch.randn(9, 4), torch.randn(9, 2)
    assert all(torch.equal(x, y) for x, y in zip(model.predict(s, a), back.predict(s, a),
                                                  strict=True))


def test_a_separate_cost_network_learns_the_cost_the_shared_one_underfits():
    """The shared net weighs the cost as 1 of S + 2 targets; its own net learns it fully.

    Same data, epochs and seed; the cost target's held-out loss must drop clearly."""
    buf = _hazard_data(n_episodes=60)
    losses = {}
    for separate in (False, True):
        cfg = ModelConfig(hidden_sizes=(32, 32), lr=3e-3, epochs=4, cost_head="classifier",
                          separate_cost=separate, device="cpu", seed=0)
        curve = DynamicsModel(4, 2, cfg).fit(buf, progress=False)
        losses[separate] = curve.test_cost[-1]
    assert losses[True] < 0.8 * losses[False], losses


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


def test_shield_settings_are_checked():
    with pytest.raises(ValueError, match="shield: got 'always'"):
        RunConfig(shield="always")
    with pytest.raises(ValueError, match="shield_source: got 'oracle'"):
        RunConfig(shield_source="oracle")
    with pytest.raises(ValueError, match="shield_lookahead: got 0"):
        RunConfig(shield_lookahead=0)
    with pytest.raises(ValueError, match="model_extra:.*RunConfig fields"):
        RunConfig(model_extra={"separate_cost": True})
    assert [shielded(RunConfig(shield="random"), p) for p in ("random", "mpc", "eval")] == [
        True, False, False]
    assert [shielded(RunConfig(shield="mpc"), p) for p in ("random", "mpc", "eval")] == [
        False, True, True]


def test_the_loop_runs_every_lever_at_once(tmp_path):
    cfg = make_config("fast", mode="ci", env_id="course_lib/PointMass-v0", planner="cem",
                      elites=10, cost_head="classifier", cost_lookahead=3, onpolicy_repeat=2,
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
    # a shielded random phase: the agent is the shield's own random exploration
    agent = ShieldedAgent(Shield(SimulatorSource(PointMassEnv()), grid_candidates(
        (-1, -1), (1, 1), 3), lookahead=2))
    assert agent.last_info is None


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
    cfg = ModelConfig(hidden_sizes=(16,), cost_head="classifier", cost_input="next_state",
                      cost_features=tuple(range(2, 10)), cost_rotations=rotations,
                      device="cpu")
    model = DynamicsModel(10, 2, cfg)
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
        cfg = ModelConfig(hidden_sizes=(32, 32), lr=3e-3, epochs=15, cost_head="classifier",
                          cost_input="next_state", cost_features=tuple(range(2, 10)),
                          cost_rotations=rotations, device="cpu", seed=0)
        model = DynamicsModel(10, 2, cfg)
        model.fit(train_data, progress=False)
        with torch.no_grad():
            g = torch.sigmoid(model.cost_net(model.cost_inputs(torch.from_numpy(s1))))[:, 0]
        recall[rotations] = float((g[torch.from_numpy(c) > 0] > 0.5).float().mean())
    assert recall[True] > 0.8 and recall[False] < 0.5, recall


def test_next_state_cost_settings_are_checked(tmp_path):
    with pytest.raises(ValueError, match="cost_input: got 'future'"):
        ModelConfig(cost_input="future")
    with pytest.raises(ValueError, match="cost_features: only used with cost_input"):
        ModelConfig(cost_features=(1, 2))
    with pytest.raises(ValueError, match="cost_rotations: needs cost_features"):
        ModelConfig(cost_input="next_state", cost_rotations=True)
    with pytest.raises(ValueError, match="cost_features: got index 12"):
        DynamicsModel(10, 2, ModelConfig(cost_input="next_state", cost_features=(1, 12)))
    with pytest.raises(ValueError, match="cost_features: got 'hazard_lidar', expected"):
        RunConfig(cost_input="next_state", cost_features="hazard_lidar").model_config(
            {"hazards_lidar": slice(40, 56)})
    cfg = RunConfig(cost_input="next_state", cost_features="hazards_lidar",
                    cost_rotations=True)
    assert cfg.model_config({"hazards_lidar": slice(40, 56)}).cost_features == tuple(
        range(40, 56))
    from course_lib.mpc.loop import make_model

    with pytest.raises(ValueError, match="observation parts \\['position', 'velocity'\\]"):
        make_model(cfg, 4, 2, PointMassEnv())
    with pytest.raises(ValueError, match="has no obs_layout"):
        make_model(cfg, 4, 2, object())


def test_next_state_cost_survives_save_and_load(tmp_path):
    cfg = ModelConfig(hidden_sizes=(16,), cost_head="classifier", cost_input="next_state",
                      cost_features=tuple(range(2, 10)), cost_rotations=True,
                      ensemble_size=2, device="cpu")
    model = DynamicsModel(10, 2, cfg)
    model.fit(_lidar_data(n=300), epochs=1, progress=False)
    model.save(tmp_path / "m.pt")
    back = DynamicsModel.load(tmp_path / "m.pt", device="cpu")
    s, a = torch.rand(6, 10), torch.rand(6, 2)
    assert torch.equal(model.predict(s, a).costs, back.predict(s, a).costs)
    assert torch.allclose(model.member(1).predict(s, a).costs, model.predict(s, a).costs[1],
                          atol=1e-6)


# ------------------------------------------------------------------ memorising episodes
def _tagged_model(seed, **extra):
    return DynamicsModel(9, 2, ModelConfig(hidden_sizes=(32, 32), lr=3e-3, epochs=10,
                                           cost_head="classifier", device="cpu", seed=seed,
                                           **extra))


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
        ModelConfig(test_split="steps")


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
    for name, extra in (("all", {"separate_cost": True}),
                        ("features", {"cost_input": "state_features", "cost_features": (8,)})):
        model = _tagged_model(seed, **extra)
        model.fit(train_data, progress=False)
        _, _, p = model.predict_numpy(test.states, test.actions)
        recall[name] = float((p[unsafe] > 0.5).mean())
    assert recall["features"] > 0.95 and recall["all"] < 0.8, recall


def test_state_features_cost_reads_only_its_entries_and_the_action(tmp_path):
    cfg = ModelConfig(hidden_sizes=(16,), cost_head="classifier", cost_input="state_features",
                      cost_features=(8,), device="cpu")
    model = DynamicsModel(9, 2, cfg)
    model.fit(tagged_episodes(n_episodes=4, steps=50), epochs=1, progress=False)
    s, a = torch.rand(5, 9), torch.rand(5, 2)
    moved = s.clone()
    moved[:, :8] += 3.0  # another place, the same proximity
    assert torch.equal(model.predict(s, a).costs, model.predict(moved, a).costs)
    assert not torch.equal(model.predict(s, a).costs, model.predict(s, a + 0.5).costs)
    model.save(tmp_path / "m.pt")
    back = DynamicsModel.load(tmp_path / "m.pt", device="cpu")
    assert torch.equal(model.predict(s, a).costs, back.predict(s, a).costs)


def test_state_features_settings_are_checked():
    with pytest.raises(ValueError, match="cost_features: cost_input='state_features' needs"):
        ModelConfig(cost_input="state_features")
    with pytest.raises(ValueError, match="cost_rotations: only with cost_input='next_state'"):
        ModelConfig(cost_input="state_features", cost_features=(1, 2), cost_rotations=True)
    layout = {"hazards_lidar": slice(40, 56), "gyro": slice(6, 9)}
    cfg = RunConfig(cost_input="state_features", cost_features="hazards_lidar,gyro")
    assert cfg.model_config(layout).cost_features == tuple(range(40, 56)) + (6, 7, 8)
    cfg = RunConfig(cost_input="state_features", cost_features=["gyro"])
    assert cfg.model_config(layout).cost_features == (6, 7, 8)
    with pytest.raises(ValueError, match="cost_features: got 'gyro,lidar', expected"):
        RunConfig(cost_input="state_features", cost_features="gyro,lidar").model_config(layout)


# ------------------------------------------------------------------ nearest readings
def test_nearest_reading_appends_each_lidars_largest_bin():
    import course_lib
    from course_lib.envs.wrappers import NearestReading
    from course_lib.mpc.loop import make_env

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
    run_env = make_env(cfg)
    assert run_env.observation_space.shape == (73,) and run_env.k == 4
    assert cfg.model_config(run_env.obs_layout).cost_features == (72,)


def test_random_hold_keeps_each_action_for_hold_decisions():
    from gymnasium.spaces import Box

    from course_lib.mpc.agent import RandomAgent

    space = Box(-1.0, 1.0, (2,))
    agent = RandomAgent(space, hold=3)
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
        RunConfig(random_hold=0)


def test_stall_statistics_separate_hovering_from_driving():
    """scripts/study_stalls.py: the share of decisions close to a hazard and the speed,
    for low-return episodes and the others, and their correlation with the return."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "study_stalls.py"
    spec = importlib.util.spec_from_file_location("study_stalls", path)
    stalls = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(stalls)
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


def test_cost_margin_inflates_the_hazards_the_planner_sees():
    """cost_margin: a planning copy of a next-state cost model judges every predicted
    reading as if it were ``margin`` higher; the model itself, and fitting, are untouched."""
    from course_lib.models import DynamicsModel, ModelConfig, ReplayBuffer

    rng = np.random.default_rng(0)
    n = 4000
    s = rng.uniform(0, 1, (n, 3)).astype(np.float32)
    a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
    s1 = s.copy()  # the state does not move; the cost is "entry 2 above 0.8"
    c = (s1[:, 2] > 0.8).astype(np.float32)
    buf = ReplayBuffer(3, 1, capacity=n)
    buf.add_episode(s, a, s1, np.zeros(n, np.float32), c, np.zeros(n, bool), iteration=1)
    model = DynamicsModel(3, 1, ModelConfig(hidden_sizes=(32, 32), epochs=30, lr=3e-3,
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
    from gymnasium.spaces import Box

    from course_lib.mpc.loop import make_agent

    cfg = RunConfig(cost_input="next_state", cost_features=[2], separate_reward=True,
                    cost_head="classifier", planner="cem", samples=20, elites=5)
    box = Box(-1.0, 1.0, (1,))
    assert make_agent(cfg.replace(cost_margin=0.1), model, box).planner.model.cost_margin == 0.1
    assert make_agent(cfg, model, box).planner.model is model  # no margin, no copy
    with pytest.raises(ValueError, match="cost_margin: got -0.1, expected a number >= 0"):
        model.with_cost_margin(-0.1)
    plain_model = DynamicsModel(3, 1, ModelConfig(hidden_sizes=(8,), device="cpu"))
    with pytest.raises(ValueError, match="needs a next-state cost net"):
        plain_model.with_cost_margin(0.1)
    with pytest.raises(ValueError, match="cost_margin: got 0.1, but it needs"):
        RunConfig(cost_margin=0.1)
    with pytest.raises(ValueError, match="cost_margin: got 'x', expected a number"):
        RunConfig(cost_margin="x")


def test_plan_check_sets_open_loop_plans_against_the_closed_loop():
    """scripts/study_plans.py: the closed loop's return over the H decisions after each
    check, and the means over checks (all, and in low-return episodes)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "study_plans.py"
    spec = importlib.util.spec_from_file_location("study_plans", path)
    plans = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plans)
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
