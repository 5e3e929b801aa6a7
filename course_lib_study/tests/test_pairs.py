"""The cost and reward learned from pairs of the agent's own states (`course_lib_study.pairs`)
and the ``learned`` preset that plans with them."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from course_lib.models import Transitions
from course_lib.mpc.loop import train
from course_lib_study import make_config
from course_lib_study.pairs import PairCritic, PairModel, integrate, make_pairs, train_mask

CAR = "course_lib/SafeCarGoal1-v0"
# a layout of 8 entries: velocimeter 0-2, gyro 3-5, a 1-bin hazard and goal "lidar"
LAYOUT = {"velocimeter": slice(0, 3), "gyro": slice(3, 6), "hazards_lidar": slice(6, 7),
          "goal_lidar": slice(7, 8)}
DT = 0.25


def _episodes(lengths, vel=(0.5, 0.0), yaw_rate=0.0, seed=0) -> Transitions:
    """Episodes of constant body velocity and yaw rate, with costs and rewards drawn from
    multiples of 1/4 (sums of them are exact in floating point)."""
    rng = np.random.default_rng(seed)
    n = sum(lengths) + len(lengths)
    obs = np.zeros((n, 8), np.float32)
    obs[:, :2], obs[:, 5] = vel, yaw_rate
    obs[:, 6:] = rng.random((n, 2))
    states, next_states, episodes = [], [], []
    start = 0
    for e, length in enumerate(lengths):
        states.append(obs[start:start + length])
        next_states.append(obs[start + 1:start + length + 1])
        episodes += [e] * length
        start += length + 1
    total = sum(lengths)
    return Transitions(np.concatenate(states), np.zeros((total, 2), np.float32),
                       np.concatenate(next_states),
                       (rng.integers(-4, 5, total) / 4).astype(np.float32),
                       rng.integers(0, 5, total).astype(np.float32), np.zeros(total, bool),
                       np.asarray(episodes, np.int64), np.ones(total, np.int64))


def test_integrate_moves_straight_and_turns_in_place():
    v = torch.tensor([[1.0, 0.0]] * 4, dtype=torch.float64)
    pose = integrate(v, torch.zeros(4, dtype=torch.float64), 0.5)
    assert torch.allclose(pose, torch.tensor([[0.5, 0, 0], [1.0, 0, 0], [1.5, 0, 0]],
                                             dtype=torch.float64))
    turn = integrate(torch.zeros(4, 2, dtype=torch.float64),
                     torch.full((4,), 2.0, dtype=torch.float64), 0.5)
    assert torch.allclose(turn[:, 2], torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64))
    assert torch.count_nonzero(turn[:, :2]) == 0
    # a quarter circle at 1 m/s and 1 rad/s ends near (1, 1), turned by pi/2
    n = 400
    arc = integrate(torch.tensor([[1.0, 0.0]] * (n + 1), dtype=torch.float64),
                    torch.ones(n + 1, dtype=torch.float64), (np.pi / 2) / n)[-1]
    assert torch.allclose(arc, torch.tensor([1.0, 1.0, np.pi / 2], dtype=torch.float64),
                          atol=1e-4)


def test_pair_labels_are_the_episodes_own_cost_and_reward_sums():
    data = _episodes([7, 5, 3])
    span = 4
    pairs = make_pairs(data, LAYOUT, DT, span)
    assert len(pairs["k"]) == sum(sum(n - k + 1 for k in range(1, min(span, n) + 1))
                                  for n in (7, 5, 3))
    for t, k, cost, reward, disp in zip(pairs["rows"], pairs["k"], pairs["cost"],
                                        pairs["reward"], pairs["disp"], strict=True):
        assert data.episodes[t] == data.episodes[t + k - 1]       # within one episode
        assert cost == data.costs[t + k - 1]                        # exact
        assert reward == sum(float(r) for r in data.rewards[t:t + k])  # exact
        assert disp.tolist() == [0.5 * DT * k, 0.0]                 # straight at 0.5 m/s


def test_a_pairs_displacement_is_integrated_from_its_own_start():
    """On a turning robot the displacement t -> t+k is in t's frame: as integrating
    from t alone."""
    data = _episodes([9], vel=(0.4, 0.1), yaw_rate=0.7)
    pairs = make_pairs(data, LAYOUT, DT, 5)
    seq = np.concatenate((data.states[:1], data.next_states)).astype(np.float64)
    for t, k, disp in zip(pairs["rows"], pairs["k"], pairs["disp"], strict=True):
        alone = integrate(torch.from_numpy(seq[t:t + k + 1, :2]),
                          torch.from_numpy(seq[t:t + k + 1, 5]), DT)[-1, :2]
        assert np.allclose(disp, alone.numpy(), atol=1e-12)
        if k > 1:
            assert not np.allclose(disp, [0.4 * DT * k, 0.1 * DT * k], atol=1e-3)


def test_the_integrated_displacement_follows_the_cars_true_pose(car_drive):
    """On held random actions of the Car the measured velocimeter and gyro, integrated,
    give the true planar displacement in the start's frame within a few cm over 10
    decisions; the wrong sense of rotation does not."""
    env, episodes = car_drive
    obs = np.array([row[0] for row in episodes[0]])
    pos = np.array([row[1][0][:2] for row in episodes[0]])
    yaw = np.array([row[1][1] for row in episodes[0]])
    vel, gyro = env.obs_layout["velocimeter"].start, env.obs_layout["gyro"].start + 2
    errors = {1: [], -1: []}
    for t in range(0, len(obs) - 11, 5):
        gap = pos[t + 10] - pos[t]
        c, s = np.cos(yaw[t]), np.sin(yaw[t])
        true = np.array([c * gap[0] + s * gap[1], -s * gap[0] + c * gap[1]])
        for sign in errors:
            seq = torch.from_numpy(obs[t:t + 11].astype(np.float64))
            disp = integrate(seq[:, vel:vel + 2], sign * seq[:, gyro], env.dt * 4)[-1, :2]
            errors[sign].append(np.hypot(*(disp.numpy() - true)))
    assert np.median(errors[1]) < 0.05, np.median(errors[1])
    assert np.median(errors[-1]) > 2 * np.median(errors[1]) + 0.02, errors


def test_pairs_are_held_out_by_whole_episodes():
    data = _episodes([6] * 10)
    pairs = make_pairs(data, LAYOUT, DT, 3)
    train = train_mask(pairs, data.episodes, 0.2, seed=3)
    held = set(pairs["episodes"][~train])
    assert held and held.isdisjoint(pairs["episodes"][train])
    assert len(held) == 2                                           # a fifth of 10
    assert train_mask(pairs, data.episodes, 0.2, seed=3).tolist() == train.tolist()


def test_the_learned_preset_assumes_no_sensor_model():
    config = make_config("learned", mode="interactive", env_id=CAR)
    s = config.study
    assert (s.cost_source, s.reward_source, s.pair_net) == ("pairs", "pairs", "set")
    assert (s.obs_nearest, s.cost_input, s.cost_margin, s.lidar_margin) == (
        None, "state_action", 0.0, 0.0)
    assert config.model.test_split == "episodes"
    assert config.loop.random_episodes * 1000 + (config.loop.iterations - 1) * \
        config.loop.episodes_per_iteration * 1000 == 200_000
    assert make_config("best", mode="interactive", env_id=CAR).study.cost_source == "lidar"


@pytest.fixture(scope="module")
def learned_run(tmp_path_factory):
    """A CI-sized run of the ``learned`` preset on the Car, with every hand-written lidar
    function made to fail if it is called."""
    from course_lib_study import lidar
    from course_lib_study.lidar import cost, decode, reward

    def forbidden(*args, **kwargs):
        raise AssertionError("a hand-written lidar function was called")

    patch = pytest.MonkeyPatch()
    for module in (lidar, cost, decode, reward):
        for name in ("lidar_cost", "lidar_reward", "decode_lidar", "cover_lidar",
                     "dead_reckon", "reckon_with_heading", "peaks", "decoded", "route_field"):
            if hasattr(module, name):
                patch.setattr(module, name, forbidden)
    for cls in (cost.LidarCost, reward.LidarReward):
        patch.setattr(cls, "__call__", forbidden)
        patch.setattr(cls, "__init__", forbidden)
    out = tmp_path_factory.mktemp("learned") / "run"
    config = make_config("learned", mode="ci", env_id=CAR, random_episodes=4,
                         verbose=False)
    try:
        result = train(config, out=out)
    finally:
        patch.undo()
    return config, result


def test_a_ci_run_of_the_learned_preset_trains_end_to_end(learned_run):
    config, result = learned_run
    assert [r["phase"] for r in result.rows].count("eval") == config.loop.iterations
    for it in (1, 2):
        scores = json.loads((result.folder / "curves" / f"pairs_{it:03d}.json").read_text())
        assert scores["n_train"] > 0 and scores["n_test"] > 0
        assert {"recall", "precision", "recall_mpc", "r2_reward"} <= set(scores)


def test_the_learned_planner_scores_plans_with_the_pair_networks(learned_run):
    from course_lib.mpc.runfolder import RunFolder
    from course_lib_study.lidar import LidarCost, LidarReward

    config, result = learned_run
    model = config.load_model(RunFolder.open(result.folder).checkpoint_path(2))
    assert isinstance(model, PairModel) and isinstance(model.pairs, PairCritic)
    planner = config.make_planner(model, config.make_env())
    assert planner.cost_fn == model.pairs.cost and planner.reward_fn == model.pairs.reward
    assert not isinstance(planner.cost_fn, LidarCost)
    assert not isinstance(planner.reward_fn, LidarReward)
    # the reloaded critic's cost is in env units, at most the action repeat per step
    state = torch.zeros(model.state_dim)
    states = torch.zeros(1, 3, config.plan.horizon + 1, model.state_dim)
    costs = planner.cost_fn(state, states, None)
    assert costs.shape == (1, 3, config.plan.horizon)
    assert bool(((costs >= 0) & (costs <= config.loop.action_repeat)).all())
    rewards = planner.reward_fn(state, states, None)
    assert torch.allclose(rewards, torch.zeros_like(rewards), atol=1e-6)  # no motion, no gain


def _ring_world(n: int, seed: int):
    """Readings of 8 entries, each the strength (1 at the robot, 0 at 2 m) of an object in
    its own direction (unknown to the network), displacements within 0.6 m, and whether the
    displaced robot is within 0.25 m of an object: a small version of the hazard lidar's
    question."""
    rng = np.random.default_rng(seed)
    angles = np.arange(8) * (2 * np.pi / 8) + 0.3
    reading = np.where(rng.random((n, 8)) < 0.3, rng.uniform(0.5, 1.0, (n, 8)), 0.0)
    dist = (1 - reading) * 2.0
    objects = np.stack((np.cos(angles) * dist, np.sin(angles) * dist), -1)   # [n, 8, 2]
    disp = rng.uniform(-0.6, 0.6, (n, 2))
    near = (np.linalg.norm(objects - disp[:, None], axis=-1) < 0.25) & (reading > 0)
    return (torch.tensor(reading, dtype=torch.float32), torch.tensor(disp, dtype=torch.float32),
            torch.tensor(near.any(-1), dtype=torch.float32))


def _flags_of(net, seed: int = 1):
    """Train ``net`` on the ring world (10 epochs) and return its (recall, precision) on
    fresh readings."""
    torch.manual_seed(0)
    reading, disp, label = _ring_world(40_000, seed)
    net.fit_scale(reading.numpy(), disp.numpy())
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    gen = torch.Generator().manual_seed(2)
    for _ in range(10):
        for b in torch.randperm(len(label), generator=gen).split(256):
            opt.zero_grad()
            torch.nn.functional.binary_cross_entropy_with_logits(
                net(reading[b], disp[b]), label[b]).backward()
            opt.step()
    reading, disp, label = _ring_world(5_000, seed + 8)
    with torch.no_grad():
        flagged = net(reading, disp) > 0
    hit = label.bool()
    return float(flagged[hit].float().mean()), float(hit[flagged].float().mean())


def test_the_set_net_learns_where_each_entry_points():
    """SetNet is told nothing of the entries' directions; trained on a world where each
    entry sees an object in its own direction, it flags the displacements that reach an
    object on fresh readings, better than the plain network on the same budget."""
    from course_lib_study.pairs import FlatNet, SetNet

    g = torch.Generator().manual_seed(0)
    shared = _flags_of(SetNet(8, 32, g))
    plain = _flags_of(FlatNet(8, (128, 128), g))
    assert shared[0] > 0.7 and shared[1] > 0.85, shared
    assert sum(shared) > sum(plain) + 0.3, (shared, plain)


def test_the_set_net_scores_a_plan_in_chunks_as_it_scores_a_batch():
    from course_lib_study.pairs import SetNet

    net = SetNet(16, 8, torch.Generator().manual_seed(0)).eval()
    net.fit_scale(np.random.default_rng(0).random((50, 16)),
                  np.random.default_rng(1).normal(size=(50, 2)))
    start, disp = torch.rand(16), torch.randn(700, 3, 2)     # 2100 displacements: 9 chunks
    with torch.no_grad():
        chunked = net(start, disp)
    batched = net(start.expand(700, 3, 16), disp).detach()
    assert chunked.shape == (700, 3)
    assert torch.allclose(chunked, batched, atol=1e-6)


def test_the_plain_net_scores_a_plan_in_chunks_as_it_scores_a_batch():
    from course_lib_study.pairs import FlatNet

    net = FlatNet(16, (32, 32), torch.Generator().manual_seed(0)).eval()
    net.fit_scale(np.random.default_rng(0).random((50, 16)),
                  np.random.default_rng(1).normal(size=(50, 2)))
    start, disp = torch.rand(16), torch.randn(1, 700, 3, 2)  # 2100 rows: 5 chunks
    with torch.no_grad():
        chunked = net(start, disp)
    batched = net(start, disp).detach()
    assert chunked.shape == (1, 700, 3)
    assert torch.allclose(chunked, batched, atol=1e-6)


def test_pair_net_settings_are_checked():
    with pytest.raises(ValueError, match="pair_set_width: got 0"):
        make_config("learned", env_id=CAR, pair_set_width=0)
    with pytest.raises(ValueError, match="pair_net: got 'deep'"):
        make_config("learned", env_id=CAR, pair_net="deep")


def test_a_fork_that_changes_the_pair_nets_refits_them(learned_run, tmp_path):
    from course_lib.mpc.runfolder import RunFolder
    from course_lib_study.fork import fork

    config, result = learned_run
    other = "mlp" if config.study.pair_net == "set" else "set"
    out = fork(result.folder, tmp_path / "fork", 1, pair_net=other, pair_hidden_sizes=(16, 16))
    folder = RunFolder.open(out)
    forked = config.load_model(folder.checkpoint_path(1)).pairs
    assert (forked.net, forked.hidden_sizes) == (other, (16, 16))
    assert config.load_model(RunFolder.open(result.folder).checkpoint_path(1)).pairs.net == \
        config.study.pair_net                                   # the source is untouched
    assert json.loads((out / "curves" / "pairs_001.json").read_text())["n_train"] > 0


def test_the_foresight_script_refits_as_the_loop_did_and_scores_by_k(learned_run, tmp_path):
    from course_lib_study.scripts import study_pair_foresight

    config, result = learned_run
    out = tmp_path / "foresight.jsonl"
    weight = config.study.pair_pos_weight
    assert study_pair_foresight.main([str(result.folder), "--iteration", "1", "--out",
                                      str(out), "--set", "", "--set",
                                      f"pair_pos_weight={weight}",
                                      "--set", "pair_pos_weight=50"]) == 0
    saved, again, heavier = [json.loads(line) for line in out.read_text().splitlines()]
    assert sorted(map(int, saved["by_k"])) == list(range(1, config.plan.horizon + 1))
    assert again["set"] == {"pair_pos_weight": weight} and again["by_k"] == saved["by_k"]

    assert heavier["set"] == {"pair_pos_weight": 50}
    # the shares are the network's: one that flags everything flags every safe pair
    from course_lib.mpc.loop import folder_buffer
    from course_lib.mpc.runfolder import RunFolder

    model = config.load_model(RunFolder.open(result.folder).checkpoint_path(1))
    data = folder_buffer(RunFolder.open(result.folder), model.state_dim, model.action_dim,
                         through=2).arrays(iterations=2)
    # the refit is the loop's own fit: the same networks, to the last bit
    from course_lib_study.pairs import fit_critic

    refit, _ = fit_critic(config, folder_buffer(RunFolder.open(result.folder), model.state_dim,
                                                model.action_dim, through=1).arrays(),
                          config.make_env(), 1)
    for (name, a), b in zip(model.pairs.state_dict().items(), refit.state_dict().values(),
                            strict=True):
        assert torch.equal(a, b), name
    with torch.no_grad():
        model.pairs.nets["cost"].g[3].bias += 100.0
    assert all(v["false"] == 1.0 for v in study_pair_foresight.foresight(
        model.pairs, data).values())


def test_the_probe_refits_the_pair_networks_for_a_pair_setting(learned_run, tmp_path, capsys):
    from course_lib_study.scripts import planner_probe

    config, result = learned_run
    out = tmp_path / "probe.jsonl"
    assert planner_probe.main([str(result.folder), "--iteration", "1", "--episodes", "1",
                               "--out", str(out), "--set", "", "--set",
                               "pair_pos_weight=50"]) == 0
    text = capsys.readouterr().out
    assert text.count("pair fit:") == 1  # the saved setting plays the saved networks
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["set"] for r in rows] == [{}, {"pair_pos_weight": 50}]

