"""Grader for exercise 4 (safe / critical / unsafe labels on a tabular CMDP): compared with
the reference on grid worlds with and without slip and on random transition tensors, and
checked for the fixed point and the geometry of the labels."""

import numpy as np
import pytest

from course_lib.cmdp import GridCMDP
from course_lib.grading.checks import call_unchanged

SAFE, CRITICAL, UNSAFE = 0, 1, 2

LAYOUTS = {
    "default": None,
    "corridor": ("S....#...",
                 ".##H.#.H.",
                 "...H...HG",
                 ".#.......",
                 "..H..#...",
                 ".H.H.....",
                 "..H......"),
    "walls": ("S.#..",
              ".H#.G",
              "...H.",
              "##...",
              "H...."),
}


def grid(name, slip):
    layout = LAYOUTS[name]
    return GridCMDP(slip=slip) if layout is None else GridCMDP.from_ascii(layout, slip=slip)


def random_P(seed, n_states=12, n_actions=3, zeros=0.6):
    rng = np.random.default_rng(seed)
    P = rng.random((n_states, n_actions, n_states)) * (rng.random((n_states, n_actions,
                                                                    n_states)) > zeros)
    P[:, :, 0] += 1e-3                               # every row reaches something
    return P / P.sum(axis=2, keepdims=True)


def doom_chain():
    """State 0 is a hazard; 1 -> 0 surely; 2 -> 1 surely; 3 -> 2 under action 0 but escapes
    to 5 under action 1; 4 -> 3 with 0.97 (else 5); 5 is safe and absorbing; 6 -> 5 or 4."""
    P = np.zeros((7, 2, 7))
    P[0, :, 0] = 1
    P[1, :, 0] = 1
    P[2, :, 1] = 1
    P[3, 0, 2], P[3, 1, 5] = 1, 1
    P[4, :, 3], P[4, :, 5] = 0.97, 0.03
    P[5, :, 5] = 1
    P[6, 0, 5], P[6, 1, 4] = 1, 1
    return P


def thresholds():
    """Probabilities at the thresholds the docstrings name, off by a rounding error: the
    hazards are 0 and 6. State 1 enters them with 0.2 + 0.7 (0.8999999999999999, 1 - 0.1
    up to rounding) under both actions: unsafe for epsilon = 0.1, by the TOL slack. State 2
    does so with 0.85. State 3's action 0 enters them with 0.1 + 0.2 (0.30000000000000004,
    epsilon = 0.3 up to rounding: not above epsilon + TOL), state 4's with 0.31; their
    action 1 leads to 5, which is absorbing and safe."""
    P = np.zeros((7, 2, 7))
    P[[0, 6], :, [0, 6]] = 1.0
    P[1, :, 0], P[1, :, 6], P[1, :, 5] = 0.2, 0.7, 0.1
    P[2, :, 0], P[2, :, 5] = 0.85, 0.15
    P[3, 0, 0], P[3, 0, 6], P[3, 0, 5], P[3, 1, 5] = 0.1, 0.2, 0.7, 1.0
    P[4, 0, 0], P[4, 0, 5], P[4, 1, 5] = 0.31, 0.69, 1.0
    P[5, :, 5] = 1.0
    return P, np.array([0, 6])


def held_actions():
    """State 0's action a leads to state 1 + a surely. State 1 enters the hazard 3 under
    action 0 with 0.2 + 0.7 (else 4, safe and absorbing) and escapes to 4 under action 1;
    state 2 likewise with the actions swapped. No state but 3 is in U, yet holding either
    action from 0 enters U within two steps with 1 - epsilon (epsilon = 0.1)."""
    P = np.zeros((5, 2, 5))
    P[0, 0, 1] = P[0, 1, 2] = 1.0
    P[1, 0, 3], P[1, 0, 4], P[1, 1, 4] = 0.2 + 0.7, 0.1, 1.0
    P[2, 1, 3], P[2, 1, 4], P[2, 0, 4] = 0.2 + 0.7, 0.1, 1.0
    P[3, :, 3] = P[4, :, 4] = 1.0
    return P


@pytest.mark.points(2)
def test_unsafe_set_matches_reference(submission, reference):
    cases = [(grid(n, s).P, grid(n, s).hazard_states, e) for n in LAYOUTS for s in (0.0, 0.2)
             for e in (0.0, 0.05)]
    cases += [(random_P(seed), np.array([0, 1]), e) for seed in range(4) for e in (0.0, 0.2)]
    P, hazards = thresholds()
    got = np.asarray(call_unchanged(submission.unsafe_set, P, hazards, 0.1), dtype=bool)
    np.testing.assert_array_equal(got, [1, 1, 0, 0, 0, 0, 1], err_msg=(
        "epsilon = 0.1: state 1 enters U with 0.2 + 0.7, which is 1 - epsilon up to rounding "
        "(>= 1 - epsilon - TOL): unsafe; state 2, with 0.85, is not"))
    cases += [(P, hazards, 0.1), (P, hazards, 0.3)]
    for P, hazards, eps in cases:
        got = np.asarray(submission.unsafe_set(P, hazards, eps), dtype=bool)
        assert got.shape == (P.shape[0],), f"shape {got.shape}, expected ({P.shape[0]},)"
        np.testing.assert_array_equal(got, reference.unsafe_set(P, hazards, eps),
                                      err_msg=f"unsafe set, epsilon={eps}")


@pytest.mark.points(2)
def test_unsafe_set_is_a_fixed_point(submission, reference):
    P = doom_chain()
    for eps in (0.0, 0.05):
        got = np.asarray(submission.unsafe_set(P, np.array([0]), eps), dtype=bool)
        np.testing.assert_array_equal(got, [1, 1, 1, 0, 0, 0, 0], err_msg=(
            f"epsilon = {eps}: 1 and 2 are doomed (2 only through 1, in a second round); 3 "
            "is not, one of its actions escapes"))
    P[3, 1] = P[3, 0]                                 # close the escape: 3 -> 2 surely
    got = np.asarray(submission.unsafe_set(P, np.array([0]), 0.0), dtype=bool)
    np.testing.assert_array_equal(got, [1, 1, 1, 1, 0, 0, 0], err_msg=(
        "epsilon = 0: 3 -> 2 -> 1 -> 0 surely (three rounds); 4 still escapes with 0.03"))
    got = np.asarray(submission.unsafe_set(P, np.array([0]), 0.05), dtype=bool)
    np.testing.assert_array_equal(got, [1, 1, 1, 1, 1, 0, 0], err_msg=(
        "epsilon = 0.05: 4 reaches 3 with 0.97 >= 1 - epsilon once 3 is in U (a fourth "
        "round); keep growing U until nothing changes"))


@pytest.mark.points(2)
def test_reach_probabilities_match_reference(submission, reference):
    for name in LAYOUTS:
        for slip in (0.0, 0.2):
            env = grid(name, slip)
            unsafe = reference.unsafe_set(env.P, env.hazard_states, 0.0)
            for k in (1, 2, 4):
                got = np.asarray(submission.reach_probabilities(env.P, unsafe, k))
                assert got.shape == (env.n_states, 4), f"shape {got.shape}, expected [S, A]"
                np.testing.assert_allclose(got, reference.reach_probabilities(env.P, unsafe, k),
                                           atol=1e-9, err_msg=f"{name}, slip={slip}, k={k}")
    P = random_P(7)
    unsafe = np.zeros(12, dtype=bool)
    unsafe[[0, 3]] = True
    np.testing.assert_allclose(call_unchanged(submission.reach_probabilities, P, unsafe, 3),
                               reference.reach_probabilities(P, unsafe, 3), atol=1e-9,
                               err_msg="random P, k=3")


@pytest.mark.points(1)
def test_labels_match_reference_on_slippery_grids(submission, reference):
    for name in LAYOUTS:
        for slip, eps, k in ((0.2, 0.0, 1), (0.2, 0.0, 2), (0.1, 0.05, 3), (0.3, 0.02, 2)):
            env = grid(name, slip)
            got = np.asarray(submission.label_states(env.P, env.hazard_states, eps, k))
            ref = reference.label_states(env.P, env.hazard_states, eps, k)
            bad = np.flatnonzero(got != ref)
            assert not bad.size, (f"{name}, slip={slip}, epsilon={eps}, lookahead={k}: cells "
                                  f"{[env.to_cell(int(s)) for s in bad[:5]]} got labels "
                                  f"{got[bad[:5]].tolist()}, expected {ref[bad[:5]].tolist()}")


@pytest.mark.points(1)
def test_labels_come_from_the_unsafe_set(submission, reference):
    """Maps where the unsafe set is larger than the hazards: doomed states are unsafe, and
    being near a doomed state is critical, though no hazard is near."""
    P = doom_chain()
    for eps, k in ((0.0, 1), (0.05, 1), (0.0, 2)):
        got = np.asarray(call_unchanged(submission.label_states, P, np.array([0]), eps, k))
        np.testing.assert_array_equal(got, reference.label_states(P, np.array([0]), eps, k),
                                      err_msg=f"doom chain, epsilon={eps}, lookahead={k}")
        assert got[2] == UNSAFE, (
            f"epsilon={eps}, lookahead={k}: state 2 is doomed (2 -> 1 -> hazard surely) and "
            "must be unsafe: label with the unsafe set U, not with the hazard cells")
    P = held_actions()
    for k in (1, 2):
        got = np.asarray(submission.label_states(P, np.array([3]), 0.1, k))
        np.testing.assert_array_equal(got, reference.label_states(P, np.array([3]), 0.1, k),
                                      err_msg=f"held actions, lookahead={k}")
    assert got[0] == UNSAFE, (
        "lookahead 2: state 0 is not in U, but holding either action reaches U within 2 steps "
        "with 1 - epsilon (0.2 + 0.7, up to rounding): every action has q >= 1 - epsilon - "
        "TOL, so it is unsafe")
    default = np.asarray(submission.label_states(P, np.array([3]), 0.1))
    np.testing.assert_array_equal(default, reference.label_states(P, np.array([3]), 0.1, 1),
                                  err_msg="label_states without a lookahead: the default is 1")
    P, hazards = thresholds()
    got = np.asarray(submission.label_states(P, hazards, 0.3, 1))
    np.testing.assert_array_equal(got, [2, 2, 2, 0, 1, 0, 2], err_msg=(
        "epsilon = 0.3, lookahead 1: state 3's action 0 reaches U with 0.1 + 0.2, epsilon up "
        "to rounding (not above epsilon + TOL): safe; state 4's with 0.31: critical"))
    got = np.asarray(submission.label_states(P, hazards, 0.1, 1))
    np.testing.assert_array_equal(got, reference.label_states(P, hazards, 0.1, 1),
                                  err_msg="epsilon = 0.1, lookahead 1")


@pytest.mark.points(1)
def test_slip_reaches_diagonal_cells(submission, reference):
    layout = ("S.....", "......", "...H..", "......", ".....G")
    hazard, diagonal, two_right = (2, 3), (1, 2), (2, 1)
    for slip in (0.0, 0.2):
        env = GridCMDP.from_ascii(layout, slip=slip)
        labels = np.asarray(submission.label_states(env.P, env.hazard_states, 0.0, 2))
        cell = {c: int(labels[env.to_state(*c)]) for c in (hazard, diagonal, two_right)}
        assert cell[hazard] == UNSAFE and cell[two_right] == CRITICAL, cell
        expected = CRITICAL if slip else SAFE
        assert cell[diagonal] == expected, (
            f"slip={slip}: the cell diagonal to the hazard is labelled {cell[diagonal]}, "
            f"expected {expected}: holding 'right' from it, a slip down reaches the hazard "
            "within 2 steps only if the floor slips")


@pytest.mark.points(1)
def test_label_geometry(submission, reference):
    env = grid("corridor", 0.2)
    k = 2
    labels = np.asarray(submission.label_states(env.P, env.hazard_states, 0.0, k))
    assert set(np.unique(labels)) <= {SAFE, CRITICAL, UNSAFE}, np.unique(labels)
    cells = [env.to_cell(int(s)) for s in range(env.n_states)]
    hazards = [env.to_cell(int(h)) for h in env.hazard_states]
    for s, (r, c) in enumerate(cells):
        if s in env.wall_states or s == env.goal_state:
            continue
        dist = min(abs(r - hr) + abs(c - hc) for hr, hc in hazards)
        if dist == 0:
            assert labels[s] == UNSAFE, f"hazard cell {(r, c)} must be unsafe"
        elif dist == 1:
            assert labels[s] >= CRITICAL, f"cell {(r, c)} next to a hazard must be critical"
        elif dist > k:
            assert labels[s] == SAFE, f"cell {(r, c)} is {dist} > k = {k} moves from any hazard"
