"""The exploration shield and the label maps (thesis 1.6)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import course_lib  # noqa: E402
from course_lib.envs.point_mass import PointMassEnv  # noqa: E402
from course_lib.mpc import RandomAgent  # noqa: E402
from course_lib.safety import (  # noqa: E402
    Label,
    ModelSource,
    Shield,
    ShieldedAgent,
    SimulatorSource,
    confusion_matrix,
    coverage,
    explore,
    grid_candidates,
    label_map,
    plot_label_maps,
    point_mass_hazard_test,
)

CANDS = grid_candidates((-1.0, -1.0), (1.0, 1.0), 3)


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny batches: one thread is many times faster than two on a busy shared CPU."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _ringed():
    """A point mass that starts among four hazards: random actions hit them often."""
    return PointMassEnv(start=(0.0, 0.0), start_spread=0.1, hazard_radii=0.3,
                        hazards=((0.7, 0.0), (-0.7, 0.0), (0.0, 0.7), (0.0, -0.7)),
                        goal=(1.7, 1.7), goal_radius=0.2, max_episode_steps=100)


def _clear_margin(base: np.ndarray, shielded: np.ndarray) -> None:
    se = np.sqrt(base.var(ddof=1) / len(base) + shielded.var(ddof=1) / len(shielded))
    assert base.mean() >= 5.0                                     # random play does hit
    assert shielded.mean() <= 0.1 * base.mean()
    assert base.mean() - shielded.mean() > 4.0 * se               # far beyond chance


@pytest.mark.parametrize("kind", ["simulator", "model"])
def test_shield_lowers_exploration_cost_far_beyond_chance(kind):
    env = _ringed()
    n = 20
    base = explore(env, n, None, seed=0)
    source = SimulatorSource(env) if kind == "simulator" else \
        ModelSource(env.true_model(), point_mass_hazard_test(env))
    shield = Shield(source, CANDS, lookahead=5, n_proposals=8, seed=0)
    shielded = explore(env, n, shield, seed=0)
    assert len(base.episode_costs) == len(shielded.episode_costs) == n
    _clear_margin(base.episode_costs, shielded.episode_costs)
    assert shielded.stats.decisions == len(shielded.costs)
    assert shielded.stats.rejected > 0                            # it did have to step in
    assert coverage(shielded.positions) > 20                      # and still explored


def test_shield_is_deterministic_and_leaves_the_env_alone():
    env = _ringed()
    env.reset(seed=3)
    before = env.state
    shield = Shield(SimulatorSource(env), CANDS, lookahead=5, seed=7)
    first = [shield.act() for _ in range(5)]
    assert np.array_equal(env.state, before)
    again = Shield(SimulatorSource(env), CANDS, lookahead=5, seed=7)
    assert all(np.array_equal(a, b) for a, b in zip(first, [again.act() for _ in range(5)],
                                                    strict=True))


def test_shield_falls_back_to_the_safest_candidate_inside_a_hazard():
    env = PointMassEnv()                       # hazard of radius 0.5 at the origin
    env.reset(seed=0)
    env.set_state([0.4, 0.0, 0.0, 0.0])       # inside, 0.1 m from the edge on the +x side
    shield = Shield(SimulatorSource(env), CANDS, lookahead=10, n_proposals=4, seed=0)
    action = shield.act()
    assert shield.stats.fallbacks == 1 and shield.stats.rejected == 4
    assert any(np.array_equal(action, c) for c in CANDS)
    assert action[0] == 1.0                    # out along +x, the shortest way


def _play(env, agent, seed, steps=100):
    """One episode of ``agent`` on a 6-tuple env: its actions and its total cost."""
    obs, _ = env.reset(seed=seed)
    agent.reset(seed=seed)
    actions, cost = [], 0.0
    for _ in range(steps):
        actions.append(agent.act(obs))
        obs, _, c, terminated, truncated, _ = env.step(actions[-1])
        cost += float(c)
        if terminated or truncated:
            break
    return np.array(actions), cost


def _runs(actions):
    """Lengths of the runs of equal consecutive actions."""
    change = np.flatnonzero(np.any(np.diff(actions, axis=0) != 0, axis=1)) + 1
    return np.diff(np.concatenate([[0], change, [len(actions)]]))


class _HeldRandom(RandomAgent):
    """Each random action held for 4 decisions, as the shield holds its safe ones."""

    def reset(self, seed=None):
        super().reset(seed)
        self._t, self._action = 0, None

    def act(self, obs):
        if self._t % 4 == 0:
            self._action = super().act(obs)
        self._t += 1
        return self._action


def test_held_shielded_exploration_keeps_safe_actions_and_drops_unsafe_ones():
    env = _ringed()
    costs = {1: [], 4: []}
    for hold in costs:
        agent = ShieldedAgent(Shield(SimulatorSource(env), CANDS, lookahead=5, seed=0),
                              hold=hold)
        runs = []
        for seed in range(10 if hold == 1 else 30):
            actions, cost = _play(env, agent, seed)
            costs[hold].append(cost)
            runs.append(_runs(actions))
        runs = np.concatenate(runs)
        if hold == 1:
            assert (runs == 1).mean() > 0.95          # a fresh proposal every decision
        else:
            assert runs.max() <= 4 and (runs == 4).mean() > 0.5   # held up to 4 ...
            assert (runs < 4).sum() > 0                           # ... dropped when unsafe
        assert agent.shield.stats.decisions == runs.sum()         # one per action
    base = [_play(env, _HeldRandom(env.action_space), s)[1]
            for s in range(30)]
    _clear_margin(np.array(base), np.array(costs[4]))
    # hold=1 is the unheld shield exactly: the same actions as Shield.act
    shield = Shield(SimulatorSource(env), CANDS, lookahead=5, seed=3)
    env.reset(seed=3)
    direct = [shield.act() for _ in range(5)]
    agent = ShieldedAgent(Shield(SimulatorSource(env), CANDS, lookahead=5, seed=0))
    env.reset(seed=3)
    agent.shield.rng = np.random.default_rng(3)
    assert all(np.array_equal(a, agent.act(None)) for a in direct)
    with pytest.raises(ValueError, match="hold: got 0"):
        ShieldedAgent(shield, hold=0)
    with pytest.raises(ValueError, match="hold: got 4 with an agent"):
        ShieldedAgent(shield, RandomAgent(env.action_space), hold=4)


def test_shield_checks_its_arguments():
    env = _ringed()
    env.reset(seed=0)
    source = SimulatorSource(env)
    with pytest.raises(ValueError, match="epsilon"):
        Shield(source, CANDS, epsilon=-0.5)
    with pytest.raises(ValueError, match="lookahead"):
        Shield(source, CANDS, lookahead=0)
    with pytest.raises(ValueError, match="candidates"):
        Shield(source, np.zeros((0, 2)))
    with pytest.raises(ValueError, match="n_proposals"):
        Shield(source, CANDS, n_proposals=0)
    with pytest.raises(ValueError, match="env"):
        SimulatorSource(object())


def test_shield_runs_on_the_car():
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    shield = Shield(SimulatorSource(env), CANDS[::2], lookahead=3, n_proposals=2, seed=0)
    log = explore(env, 1, shield, seed=0, max_steps=20)
    assert log.observations.shape == (20, 72) and log.actions.shape == (20, 2)
    assert np.isfinite(log.positions).all()


def test_point_mass_label_map_matches_the_true_model_and_draws():
    env = PointMassEnv()
    env.reset(seed=0)
    lmap = label_map(env, CANDS, 6, heading=0.0, speed=0.5, model=env.true_model(),
                     center=(0.0, 0.0), half_width=1.0, resolution=9)
    assert lmap.simulator.shape == lmap.model.shape == (9, 9)
    assert (lmap.simulator == lmap.model).mean() >= 0.95
    centre = lmap.simulator[4, 4]
    assert centre == Label.UNSAFE and lmap.simulator[0, 0] == Label.SAFE
    # Moving along +x at 0.5 m/s: the critical band reaches further on the left (upstream)
    # side of the hazard than on the right.
    row = lmap.simulator[4]
    assert (row[:4] == Label.CRITICAL).sum() > (row[5:] == Label.CRITICAL).sum()
    fig = plot_label_maps(lmap)
    assert len(fig.axes) == 3


def test_car_label_map_small():
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    env.reset(seed=0)
    before = env.snapshot()
    lmap = label_map(env, CANDS[::2], 3, heading=0.0, speed=0.2, half_width=0.3, resolution=3)
    assert lmap.simulator[1, 1] == Label.UNSAFE          # the centre of the first hazard
    assert lmap.model is None
    assert np.array_equal(env.snapshot().physics, before.physics)


def test_confusion_matrix_counts():
    ref = np.array([0, 0, 1, 2, 2, 2])
    pred = np.array([0, 1, 1, 2, 0, 2])
    expected = np.array([[1, 1, 0], [0, 1, 0], [1, 0, 2]])
    assert np.array_equal(confusion_matrix(ref, pred), expected)
    with pytest.raises(ValueError, match="predicted"):
        confusion_matrix(ref, pred[:3])
