"""Exact labels on hand-built grids, worked out by hand in each test (thesis 1.6)."""

from __future__ import annotations

import numpy as np
import pytest

from course_lib.cmdp.tabular import GridCMDP
from course_lib.safety import Label, grid_labels, reach_probabilities, tabular_labels, unsafe_set

S, C, U = int(Label.SAFE), int(Label.CRITICAL), int(Label.UNSAFE)
UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3

# One row: states 0..4 = S . H . G. Moves up or down leave the grid, so they stay put.
ROW = ("S.H.G",)


def test_row_without_slip_hold_lookahead_grows_the_critical_band():
    env = GridCMDP.from_ascii(ROW, slip=0.0)
    one = grid_labels(env, epsilon=0.0, lookahead=1)
    # Only the cells next to the hazard have an action that enters it.
    assert one.labels.tolist() == [S, C, U, C, S]
    assert one.rounds == 1 and one.unsafe.tolist() == [False, False, True, False, False]
    two = grid_labels(env, epsilon=0.0, lookahead=2)
    # Holding "right" from the start reaches the hazard on step 2; the goal is absorbing.
    assert two.labels.tolist() == [C, C, U, C, S]
    assert two.reach[0, RIGHT] == 1.0 and two.reach[0, LEFT] == 0.0


def test_row_without_slip_safest_continuation_ignores_depth():
    env = GridCMDP.from_ascii(ROW, slip=0.0)
    # After "right" to cell 1 the safest policy steps away, so the start stays safe.
    for k in (1, 2, 5):
        assert grid_labels(env, 0.0, k, continuation="safest").labels.tolist() == [S, C, U, C, S]


def test_row_with_slip_reach_probabilities_and_labels():
    env = GridCMDP.from_ascii(ROW, slip=0.3)  # intended move 0.7, each other move 0.1
    one = grid_labels(env, epsilon=0.05, lookahead=1)
    np.testing.assert_allclose(one.reach[1], [0.1, 0.7, 0.1, 0.1])   # up, right, down, left
    np.testing.assert_allclose(one.reach[3], [0.1, 0.1, 0.1, 0.7])   # right would be the goal
    np.testing.assert_allclose(one.reach[0], 0.0)
    assert one.labels.tolist() == [S, C, U, C, S]

    hold = grid_labels(env, epsilon=0.05, lookahead=2)
    # right, held: 0 -> 1 with 0.7, then 1 -> H with 0.7; up, held: slip to 1 (0.1), slip on (0.1).
    assert hold.reach[0, RIGHT] == pytest.approx(0.49)
    assert hold.reach[0, UP] == pytest.approx(0.01)
    assert hold.labels[0] == C

    safest = grid_labels(env, epsilon=0.05, lookahead=2, continuation="safest")
    # right, then the safest action from cell 1 (risk 0.1): 0.7 * 0.1.
    assert safest.reach[0, RIGHT] == pytest.approx(0.07)
    assert safest.labels[0] == C                      # 0.07 > 0.05
    assert grid_labels(env, 0.1, 2, continuation="safest").labels[0] == S   # 0.07 <= 0.1


SURROUNDED = (
    "S.....",
    "..H...",
    ".H.H..",
    "..H..G",
)


@pytest.mark.parametrize("slip", [0.0, 0.2])
def test_cell_walled_in_by_hazards_is_unsafe_by_the_fixed_point(slip):
    env = GridCMDP.from_ascii(SURROUNDED, slip=slip)
    trapped = env.to_state(2, 2)
    result = grid_labels(env, epsilon=0.0, lookahead=1)
    assert result.labels[trapped] == U                 # every move, slipped or not, is a hazard
    assert trapped not in env.hazard_states.tolist()   # ... though it costs nothing itself
    assert result.rounds == 2                          # one round of growth, one to confirm
    assert result.labels[env.to_state(2, 4)] == C       # left of it lies a hazard
    assert result.labels[env.to_state(0, 5)] == S        # far from every hazard
    assert all(result.labels[h] == U for h in env.hazard_states)
    assert result.labels[env.goal_state] == S


def test_fixed_point_propagates_through_a_chain():
    # 0 -> 1 -> 2 (hazard) whatever the action; state 3 may stay or jump to 0.
    P = np.zeros((4, 2, 4))
    P[0, :, 1] = 1.0
    P[1, :, 2] = 1.0
    P[2, :, 2] = 1.0
    P[3, 0, 3] = 1.0
    P[3, 1, 0] = 1.0
    mask, rounds = unsafe_set(P, [2], epsilon=0.0)
    assert mask.tolist() == [True, True, True, False] and rounds == 3
    assert tabular_labels(P, [2]).labels.tolist() == [U, U, U, C]
    # With epsilon = 0.3 a 75% chance of doom counts as doom.
    P[0, :, 1], P[0, :, 3] = 0.75, 0.25
    assert unsafe_set(P, [2], epsilon=0.0)[0].tolist() == [False, True, True, False]
    assert unsafe_set(P, [2], epsilon=0.3)[0].tolist() == [True, True, True, False]


def test_default_grid_labels_grow_with_lookahead():
    env = GridCMDP(slip=0.1)
    previous = None
    for k in (1, 2, 4, 8):
        labels = grid_labels(env, epsilon=0.05, lookahead=k).labels
        assert labels.shape == (env.n_states,)
        if previous is not None:
            assert (labels >= previous).all()   # looking further can only reveal more danger
        previous = labels
    assert (previous[env.hazard_states] == U).all()


@pytest.mark.parametrize("epsilon", [-0.1, 1.5, True, "0.1"])
def test_bad_epsilon_names_the_parameter(epsilon):
    env = GridCMDP.from_ascii(ROW)
    with pytest.raises(ValueError, match="epsilon"):
        grid_labels(env, epsilon=epsilon)


@pytest.mark.parametrize("lookahead", [0, -2, 1.5, True])
def test_bad_lookahead_names_the_parameter(lookahead):
    env = GridCMDP.from_ascii(ROW)
    with pytest.raises(ValueError, match="lookahead"):
        grid_labels(env, lookahead=lookahead)


def test_bad_tensors_and_options_are_refused():
    env = GridCMDP.from_ascii(ROW)
    with pytest.raises(ValueError, match="continuation"):
        grid_labels(env, continuation="greedy")
    with pytest.raises(ValueError, match="P"):
        tabular_labels(np.ones((3, 2)), [0])
    with pytest.raises(ValueError, match="hazard_states"):
        tabular_labels(env.P, [99])
    with pytest.raises(ValueError, match="unsafe"):
        reach_probabilities(env.P, np.zeros(3, dtype=bool), 1)
