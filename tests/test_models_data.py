"""Replay buffer, split and random-data collection (thesis 2.5.1, 3.3, Algorithm 4)."""

import gymnasium
import numpy as np
import pytest

from course_lib.cmdp.base import CMDPEnv
from course_lib.models import ReplayBuffer, collect_random, split_indices


class DriftCMDP(CMDPEnv):
    """A tiny real CMDP: s' = 0.9 s + a, cost 1 outside |s_0| < 1, episodes of 7 steps."""

    def __init__(self):
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (3,), np.float64)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float64)

    def reset(self, *, seed=None, options=None):
        self.rng = np.random.default_rng(seed) if seed is not None else self.rng
        self.s, self.t = self.rng.normal(size=3), 0
        return self.s.copy(), {}

    def step(self, action):
        self.s = 0.9 * self.s + np.array([action[0], action[1], 0.0])
        self.t += 1
        cost = float(abs(self.s[0]) >= 1.0)
        return self.s.copy(), float(-abs(self.s).sum()), cost, False, self.t >= 7, {}


def _fill(buf, n, start=0):
    for i in range(start, start + n):
        s = np.full(buf.state_dim, i, np.float32)
        buf.add(s, np.zeros(buf.action_dim), s + 1, i, 0.0, done=(i % 4 == 3))


def test_capacity_overwrites_oldest_first():
    buf = ReplayBuffer(2, 1, capacity=10)
    _fill(buf, 15)
    assert len(buf) == 10
    t = buf.arrays()
    np.testing.assert_array_equal(t.rewards, np.arange(5, 15, dtype=np.float32))
    np.testing.assert_array_equal(t.states[:, 0], np.arange(5, 15))
    assert t.states.dtype == np.float32 and t.actions.dtype == np.float32


def test_episode_ids_and_iterations():
    buf = ReplayBuffer(2, 1, capacity=100)
    _fill(buf, 8)  # done after rows 3 and 7 -> episodes 0, 1
    buf.add_episode(np.zeros((5, 2)), np.zeros((5, 1)), np.ones((5, 2)), np.zeros(5),
                    np.zeros(5), iteration=1)
    t = buf.arrays()
    np.testing.assert_array_equal(t.episodes, [0] * 4 + [1] * 4 + [2] * 5)
    assert t.dones[-1] and not t.dones[-2]
    assert buf.iterations_present == [0, 1]
    newest = buf.arrays(iterations=1)
    assert len(newest.rewards) == 5 and (newest.iterations == 1).all()
    assert len(buf.arrays(iterations=[0, 1]).rewards) == 13


def test_add_episode_after_open_episode_starts_new_id():
    buf = ReplayBuffer(1, 1, capacity=20)
    buf.add([0.0], [0.0], [1.0], 0.0, 0.0, done=False)
    buf.add_episode(np.zeros((3, 1)), np.zeros((3, 1)), np.zeros((3, 1)), np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(buf.arrays().episodes, [0, 1, 1, 1])


def test_npz_round_trip(tmp_path):
    buf = ReplayBuffer(2, 1, capacity=6)
    _fill(buf, 9)          # wrapped around
    buf.iteration = 3
    path = tmp_path / "buf.npz"
    buf.save(path)
    back = ReplayBuffer.load(path)
    assert (back.state_dim, back.action_dim, back.capacity, back.iteration) == (2, 1, 6, 3)
    for a, b in zip(buf.arrays(), back.arrays(), strict=True):
        np.testing.assert_array_equal(a, b)
    back.add(np.zeros(2), [0.0], np.zeros(2), 99.0, 0.0, True)  # keeps working as a ring
    assert back.arrays().rewards[-1] == 99.0 and len(back) == 6


def test_npz_foreign_and_wrong_version(tmp_path):
    foreign = tmp_path / "other.npz"
    np.savez(foreign, x=np.zeros(3))
    with pytest.raises(ValueError, match="other.npz"):
        ReplayBuffer.load(foreign)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="junk.npz"):
        ReplayBuffer.load(junk)
    buf = ReplayBuffer(1, 1, 4)
    _fill(buf, 2)
    path = tmp_path / "b.npz"
    buf.save(path)
    data = dict(np.load(path))
    data["format_version"] = np.int64(99)
    np.savez(path, **data)
    with pytest.raises(ValueError, match="format_version 99"):
        ReplayBuffer.load(path)


def test_bad_input_names_the_parameter():
    buf = ReplayBuffer(3, 2, 10)
    with pytest.raises(ValueError, match=r"state: got shape \(4,\)"):
        buf.add(np.zeros(4), np.zeros(2), np.zeros(3), 0, 0, False)
    with pytest.raises(ValueError, match="next_state: contains NaN"):
        buf.add(np.zeros(3), np.zeros(2), [0, np.nan, 0], 0, 0, False)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(3, 2, 0)
    with pytest.raises(ValueError, match="iteration"):
        buf.add(np.zeros(3), np.zeros(2), np.zeros(3), 0, 0, False, iteration=-1)


def test_split_is_seeded_80_20_and_rejects_tiny_data():
    tr, te = split_indices(100, 0.2, seed=1)
    assert len(tr) == 80 and len(te) == 20
    assert set(tr).isdisjoint(te) and len(set(tr) | set(te)) == 100
    tr2, te2 = split_indices(100, 0.2, seed=1)
    np.testing.assert_array_equal(te, te2)
    assert not np.array_equal(te, split_indices(100, 0.2, seed=2)[1])
    with pytest.raises(ValueError, match="got 1 transitions"):
        split_indices(1, 0.2)


def test_collect_random_follows_the_step_contract():
    env = DriftCMDP()
    buf = collect_random(env, n_steps=30, seed=4, progress=False)
    t = buf.arrays()
    assert len(buf) == 30 and t.states.shape == (30, 3) and t.actions.shape == (30, 2)
    assert np.abs(t.actions).max() <= 1.0
    # episodes of 7 steps: consecutive rows chain s'_t = s_{t+1} inside an episode
    np.testing.assert_array_equal(t.episodes[:14], [0] * 7 + [1] * 7)
    same = t.episodes[:-1] == t.episodes[1:]
    np.testing.assert_allclose(t.next_states[:-1][same], t.states[1:][same], rtol=1e-6)
    np.testing.assert_allclose(t.next_states, 0.9 * t.states + np.c_[t.actions, np.zeros(30)],
                               rtol=1e-5, atol=1e-6)
    again = collect_random(DriftCMDP(), n_steps=30, seed=4, progress=False).arrays()
    np.testing.assert_array_equal(t.actions, again.actions)  # seeded
