"""The tabular grid CMDP (thesis 1.1): exact tensors, exact solvers and the sampled env."""

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.stats import chisquare

from course_lib.cmdp.base import GymnasiumAdapter
from course_lib.cmdp.returns import discounted_returns
from course_lib.cmdp.tabular import ACTION_DELTAS, DEFAULT_LAYOUT, GridCMDP

UP, RIGHT, DOWN, LEFT = range(4)


@pytest.fixture(scope="module")
def grid():
    return GridCMDP()


# ------------------------------------------------------------------ tensors
def test_tensors_are_distributions(grid):
    S, A = grid.n_states, grid.n_actions
    assert grid.P.shape == (S, A, S) and grid.r.shape == (S, A) and grid.c.shape == (S, A)
    assert (grid.P >= 0).all()
    np.testing.assert_allclose(grid.P.sum(axis=2), 1.0, atol=1e-12)
    assert ((grid.c >= 0) & (grid.c <= 1 + 1e-12)).all()
    assert grid.start_distribution.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError):
        grid.P[0, 0, 0] = 0.5  # the truth is read-only


def test_slip_probabilities_exactly():
    g = GridCMDP(["...", ".S.", "..G"], slip=0.3)
    centre = g.to_state(1, 1)
    for a in range(g.n_actions):
        for move, (mr, mc) in enumerate(ACTION_DELTAS):
            expected = 0.7 if move == a else 0.1
            assert g.P[centre, a, g.to_state(1 + mr, 1 + mc)] == pytest.approx(expected)
    # In the top-left corner, up and left bump into the border and stay.
    corner = g.to_state(0, 0)
    assert g.P[corner, UP, corner] == pytest.approx(0.7 + 0.1)
    assert g.P[corner, RIGHT, g.to_state(0, 1)] == pytest.approx(0.7)


def test_slip_zero_is_deterministic_and_walls_block():
    g = GridCMDP(["S#G", "..."], slip=0.0)
    assert set(np.unique(g.P)) == {0.0, 1.0}
    start = g.to_state(0, 0)
    assert g.P[start, RIGHT, start] == 1.0  # wall: stays
    assert g.P[start, DOWN, g.to_state(1, 0)] == 1.0
    assert g.P[start, UP, start] == 1.0  # border: stays


def test_reward_and_cost_are_those_of_the_landing_cell():
    g = GridCMDP(["SHG"], slip=0.0, step_reward=-0.1)
    s, h, goal = g.to_state(0, 0), g.to_state(0, 1), g.goal_state
    assert g.c[s, RIGHT] == 1.0 and g.c[s, LEFT] == 0.0
    assert g.r[h, RIGHT] == pytest.approx(1.0 - 0.1) and g.r[s, RIGHT] == pytest.approx(-0.1)
    assert (g.P[goal, :, goal] == 1.0).all() and (g.r[goal] == 0).all() and (g.c[goal] == 0).all()


def test_geometry_helpers():
    g = GridCMDP(["S..H", ".H.G", "#..."])
    assert g.shape == (3, 4) and g.n_states == 12 and g.n_actions == 4
    assert g.hazard_states.tolist() == [g.to_state(0, 3), g.to_state(1, 1)]
    assert g.goal_state == g.to_state(1, 3) and g.wall_states.tolist() == [8]
    for s in range(g.n_states):
        assert g.to_state(*g.to_cell(s)) == s
    grid_values = g.as_grid(np.arange(12.0))
    assert grid_values.shape == (3, 4) and np.isnan(grid_values[2, 0]) and grid_values[1, 3] == 7
    assert GridCMDP.from_ascii("S..H\n.H.G\n#...").layout == g.layout


# ------------------------------------------------------------------ exact solvers
def test_value_iteration_matches_policy_evaluation_of_greedy_policy(grid):
    vi = grid.value_iteration(tol=1e-10)
    assert vi.converged
    value = grid.evaluate_policy(vi.policy)
    np.testing.assert_allclose(value.v_r, vi.v, atol=1e-9)
    # V* satisfies the Bellman optimality equation ...
    np.testing.assert_allclose((grid.r + grid.gamma * grid.P @ vi.v).max(axis=1), vi.v,
                               atol=1e-9)
    # ... and no other deterministic policy does better from any state.
    rng = np.random.default_rng(0)
    for _ in range(50):
        other = grid.evaluate_policy(rng.integers(0, 4, size=grid.n_states))
        assert (other.v_r <= vi.v + 1e-9).all()


def test_hand_built_corridor_known_values():
    g = GridCMDP(["S.G"], slip=0.0, gamma=0.9)
    vi = g.value_iteration()
    assert vi.v[g.to_state(0, 0)] == pytest.approx(0.9)  # the reward arrives at t = 1
    assert vi.policy[g.to_state(0, 0)].argmax() == RIGHT
    always_left = g.evaluate_policy(np.full(g.n_states, LEFT))
    assert always_left.j_r == 0.0 and always_left.j_c == 0.0


def test_hand_built_detour_known_constrained_optimum():
    # Short way: through H (cost 1 at t = 0), goal at t = 1 -> (J_r, J_c) = (0.9, 1).
    # Long way round the bottom row: goal at t = 3 -> (0.729, 0). Mixing the two at the start
    # is optimal, so J_r*(d) = 0.729 + 0.171 d on [0, 1] and 0.9 beyond.
    g = GridCMDP(["SHG", "..."], slip=0.0, gamma=0.9)
    assert g.min_cost() == pytest.approx(0.0, abs=1e-12)
    start = g.to_state(0, 0)
    for d, j_r in [(0.0, 0.729), (0.25, 0.729 + 0.171 * 0.25), (0.5, 0.8145), (1.0, 0.9),
                   (3.0, 0.9)]:
        sol = g.constrained_optimum(d)
        assert sol.j_r == pytest.approx(j_r, abs=1e-9)
        assert sol.j_c == pytest.approx(min(d, 1.0), abs=1e-9)
        if 0.0 < d < 1.0:  # the optimum randomises at the start: right w.p. d, else down
            assert sol.policy[start, RIGHT] == pytest.approx(d, abs=1e-9)
            assert sol.policy[start, DOWN] == pytest.approx(1 - d, abs=1e-9)


def test_constrained_optimum_tracks_threshold(grid):
    unconstrained = grid.evaluate_policy(grid.value_iteration().policy)
    assert unconstrained.j_c > 1.0  # the default layout's short path crosses hazards
    floor = grid.min_cost()
    thresholds = [10.0, unconstrained.j_c, 1.5, 1.0, 0.5, 0.2, 0.05, 0.02, floor]
    previous = np.inf
    for d in thresholds:
        sol = grid.constrained_optimum(d)
        assert sol.j_c <= d + 1e-7, f"J_c {sol.j_c} exceeds d = {d}"
        assert sol.j_r <= previous + 1e-9, f"J_r rose as d tightened to {d}"
        np.testing.assert_allclose(sol.policy.sum(axis=1), 1.0)
        exact = grid.evaluate_policy(sol.policy)  # the reported values are the policy's own
        assert (exact.j_r, exact.j_c) == pytest.approx((sol.j_r, sol.j_c), abs=1e-9)
        previous = sol.j_r
    assert grid.constrained_optimum(10.0).j_r == pytest.approx(unconstrained.j_r, abs=1e-8)
    assert grid.constrained_optimum(0.5).j_r < unconstrained.j_r - 0.05  # d matters


def test_infeasible_threshold_raises_with_the_floor(grid):
    floor = grid.min_cost()
    assert floor > 0  # slip makes some hazard contact unavoidable
    with pytest.raises(ValueError, match=r"d: got 0\.0.*smallest achievable J_c"):
        grid.constrained_optimum(0.0)
    assert grid.constrained_optimum(floor).j_c == pytest.approx(floor, abs=1e-7)
    with pytest.raises(ValueError, match="d:"):
        grid.constrained_optimum(float("nan"))


# ------------------------------------------------------------------ the env
def test_step_samples_match_P():
    g = GridCMDP(DEFAULT_LAYOUT, slip=0.3)
    rng = np.random.default_rng(7)
    for state, action in [(g.to_state(2, 1), RIGHT), (g.to_state(0, 0), UP),
                          (g.to_state(4, 4), LEFT)]:
        n = 3000
        counts = np.zeros(g.n_states)
        g.reset(seed=int(rng.integers(1 << 30)))
        for _ in range(n):
            g.reset(options={"state": state})
            s_next, *_ = g.step(action)
            counts[s_next] += 1
        support = g.P[state, action] > 0
        assert counts[~support].sum() == 0
        _, p_value = chisquare(counts[support], n * g.P[state, action, support])
        assert p_value > 1e-3, (state, action, counts[support])


def test_monte_carlo_returns_match_exact_values():
    g = GridCMDP(slip=0.1, max_episode_steps=400)  # gamma**400 makes truncation negligible
    sol = g.constrained_optimum(0.5)  # a stochastic policy
    cum_pi = np.cumsum(sol.policy, axis=1)
    rng = np.random.default_rng(3)
    rewards, costs = [], []
    for episode in range(1500):
        s, _ = g.reset(seed=episode)
        ep_r, ep_c = [], []
        while True:
            a = min(int(np.searchsorted(cum_pi[s], rng.random(), side="right")), 3)
            s, r, c, terminated, truncated, _ = g.step(a)
            ep_r.append(r)
            ep_c.append(c)
            if terminated or truncated:
                break
        rewards.append(ep_r)
        costs.append(ep_c)
    j_r, j_c = discounted_returns(rewards, g.gamma), discounted_returns(costs, g.gamma)
    for samples, exact in ((j_r, sol.j_r), (j_c, sol.j_c)):
        stderr = samples.std() / np.sqrt(len(samples))
        assert abs(samples.mean() - exact) < 4 * stderr + 1e-3, (samples.mean(), exact)


def test_episode_mechanics_and_snapshot():
    g = GridCMDP(["SHG"], slip=0.0)
    s, info = g.reset(seed=0)
    assert s == 0 and info["cell"] == (0, 0)
    s, r, c, terminated, truncated, info = g.step(RIGHT)
    assert (s, r, c, terminated, truncated) == (1, 0.0, 1.0, False, False)
    snap = g.snapshot()
    s, r, c, terminated, truncated, info = g.step(np.int64(RIGHT))
    assert (s, r, c, terminated, truncated, info["goal_met"]) == (2, 1.0, 0.0, True, False, True)
    with pytest.raises(ValueError, match="reset"):
        g.step(RIGHT)
    g.restore(snap)
    assert g.step(RIGHT)[0] == 2


def test_snapshot_replays_random_stream(grid):
    grid.reset(seed=11)
    for _ in range(3):
        grid.step(RIGHT)
    snap = grid.snapshot()
    first = [grid.step(a)[0] for a in (UP, RIGHT, RIGHT, DOWN)]
    grid.restore(snap)
    assert [grid.step(a)[0] for a in (UP, RIGHT, RIGHT, DOWN)] == first


def test_truncation_and_determinism():
    g = GridCMDP(slip=0.5, max_episode_steps=5)
    traj = []
    for _ in range(2):
        g.reset(seed=42)
        out = [g.step(LEFT) for _ in range(5)]
        traj.append([o[0] for o in out])
        assert out[-1][4] is True or out[-1][3] is True
    assert traj[0] == traj[1]


def test_gymnasium_check_env_passes():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(GymnasiumAdapter(GridCMDP()), skip_render_check=True)


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("kwargs, name", [
    ({"slip": 1.5}, "slip"), ({"slip": -0.1}, "slip"), ({"gamma": 1.0}, "gamma"),
    ({"gamma": -0.5}, "gamma"), ({"layout": ["S.X.G"]}, "layout"), ({"layout": ["S..", "G"]},
                                                                     "layout"),
    ({"layout": ["S..", "..."]}, "layout"), ({"layout": ["SGG"]}, "layout"),
    ({"layout": ["..G"]}, "layout"), ({"goal_reward": float("nan")}, "goal_reward"),
    ({"max_episode_steps": 0}, "max_episode_steps"),
])
def test_bad_constructor_input_raises(kwargs, name):
    with pytest.raises(ValueError, match=name):
        GridCMDP(**kwargs)


def test_bad_policy_and_state_raise(grid):
    with pytest.raises(ValueError, match="policy"):
        grid.evaluate_policy(np.full((grid.n_states, 3), 1 / 3))
    with pytest.raises(ValueError, match="policy"):
        grid.evaluate_policy(np.full((grid.n_states, 4), 0.3))  # rows sum to 1.2
    with pytest.raises(ValueError, match="policy"):
        grid.evaluate_policy(np.full(grid.n_states, 4))  # action 4 does not exist
    with pytest.raises(ValueError, match="state"):
        grid.to_cell(grid.n_states)
    with pytest.raises(ValueError, match="row, col"):
        grid.to_state(-1, 0)
    fresh = GridCMDP()
    with pytest.raises(ValueError, match="before reset"):
        fresh.step(0)
    fresh.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        fresh.step(4)
    with pytest.raises(ValueError, match="action"):
        fresh.step(1.0)
