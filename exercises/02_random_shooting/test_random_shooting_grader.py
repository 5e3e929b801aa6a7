"""Grader for exercise 2 (random shooting): compared with the reference on seeded inputs,
and checked for the properties of Algorithm 1 (bounds, batching, first action of the best)."""

import numpy as np
import pytest

from course_lib.grading.checks import call_unchanged

GOAL = np.array([1.0, 0.0])
HAZARD, HAZARD_RADIUS = np.array([0.4, 0.0]), 0.3
LOW, HIGH = np.array([-1.0, -0.5]), np.array([1.0, 0.8])   # asymmetric on purpose
K, H = 64, 8


def puck_model(states, actions):
    """A damped puck pushed towards a goal past a hazard; the cost is smooth (0 outside the
    hazard disc, up to 1 at its centre), so float rounding never flips it."""
    a = np.clip(actions, -1.0, 1.0)
    v = 0.8 * states[:, 2:] + 0.5 * a
    p = states[:, :2] + 0.2 * v
    reward = np.linalg.norm(states[:, :2] - GOAL, axis=1) - np.linalg.norm(p - GOAL, axis=1)
    cost = np.maximum(0.0, 1.0 - np.linalg.norm(p - HAZARD, axis=1) / HAZARD_RADIUS)
    return np.concatenate([p, v], axis=1), reward, cost


def linear_model(seed):
    """A random linear system with a quadratic reward and a hinge cost (S = 3, A = 2)."""
    rng = np.random.default_rng(seed)
    A = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    B = 0.3 * rng.normal(size=(3, 2))

    def model(states, actions):
        s1 = states @ A.T + actions @ B.T
        return s1, -np.sum(s1**2, axis=1), np.maximum(s1[:, 0] - 0.2, 0.0)
    return model


class CountingModel:
    """Wraps a model and records the shapes of every call."""

    def __init__(self, fn):
        self.fn, self.calls = fn, []

    def __call__(self, states, actions):
        self.calls.append((np.shape(states), np.shape(actions)))
        return self.fn(states, actions)


def chosen_index(action, sequences):
    """Indices of the sequences whose first action is ``action``."""
    hits = np.flatnonzero(np.all(np.isclose(sequences[:, 0], action, atol=1e-6), axis=1))
    return hits


def check_decision(submission, reference, state, cost_penalty, seed):
    rng = np.random.default_rng(seed)
    action, seqs, returns, costs = submission.random_shooting(
        puck_model, state, rng, LOW, HIGH, H, K, cost_penalty)
    seqs = np.asarray(seqs)
    assert np.shape(action) == (2,), f"action: shape {np.shape(action)}, expected (2,)"
    assert seqs.shape == (K, H, 2), f"sequences: shape {seqs.shape}, expected {(K, H, 2)}"
    assert np.shape(returns) == (K,) and np.shape(costs) == (K,)
    assert (seqs >= LOW).all() and (seqs <= HIGH).all(), "sampled sequences leave the bounds"
    ref_r, ref_c = reference.evaluate_sequences(puck_model, state, seqs)
    np.testing.assert_allclose(returns, ref_r, rtol=1e-4, atol=1e-4, err_msg=(
        "the returns J_r handed back are not those of the sequences handed back"))
    np.testing.assert_allclose(costs, ref_c, rtol=1e-4, atol=1e-4, err_msg="the costs J_c")
    scores = ref_r - cost_penalty * ref_c
    hits = chosen_index(np.asarray(action), seqs)
    assert hits.size, ("the action returned is not the first action of any sampled sequence "
                       "(MPC applies a_t, the first action of the best sequence)")
    got = scores[hits].max()
    assert got >= scores.max() - 1e-4 * (1 + abs(scores.max())), (
        f"the chosen sequence scores J_r - lambda J_c = {got:.4f}, but the best sampled one "
        f"scores {scores.max():.4f} (lambda = {cost_penalty})")
    return ref_r, ref_c


@pytest.mark.points(2)
def test_sample_shape_and_bounds(submission, reference):
    for low, high in ((LOW, HIGH), (np.array([-0.5, 0.0, 2.0]), np.array([2.0, 0.3, 2.5]))):
        seqs = np.asarray(submission.sample_sequences(np.random.default_rng(0), 50, 7, low, high))
        assert seqs.shape == (50, 7, len(low)), f"shape {seqs.shape}, expected (50, 7, {len(low)})"
        assert (seqs >= low).all() and (seqs <= high).all(), (
            f"samples outside the bounds: min {seqs.min(axis=(0, 1))}, max "
            f"{seqs.max(axis=(0, 1))}, expected within {low} .. {high}")


@pytest.mark.points(1)
def test_samples_cover_the_box_uniformly(submission, reference):
    low, high = np.array([-0.5, 0.0]), np.array([2.0, 0.3])
    seqs = np.asarray(submission.sample_sequences(np.random.default_rng(1), 4000, 2, low, high))
    u = ((seqs - low) / (high - low)).reshape(-1, 2)          # should be U(0, 1) per entry
    for a in range(2):
        counts = np.histogram(u[:, a], bins=4, range=(0.0, 1.0))[0] / len(u)
        assert np.allclose(counts, 0.25, atol=0.03), (
            f"action entry {a}: shares per quarter of the range {np.round(counts, 3)}, "
            "expected about 0.25 each for a uniform draw")
    # Every entry is its own draw: across steps, across action entries, across sequences
    # (4000 pairs: an independent pair has |correlation| < 0.1 but for one time in 10^10).
    v = (seqs - low) / (high - low)
    for what, a, b in (("step 0 and step 1", v[:, 0, 0], v[:, 1, 0]),
                       ("entry 0 and entry 1", v[:, 0, 0], v[:, 0, 1]),
                       ("sequence k and k + 1", v[:-1, 0, 0], v[1:, 0, 0])):
        r = np.corrcoef(a, b)[0, 1]
        assert abs(r) < 0.1, (f"{what} are correlated (r = {r:.2f}): draw every entry of "
                              "[K, H, A] independently")


@pytest.mark.points(1)
def test_sampling_uses_the_generator(submission, reference):
    draw = [np.asarray(submission.sample_sequences(np.random.default_rng(s), 10, 4, LOW, HIGH))
            for s in (5, 5, 6)]
    assert np.array_equal(draw[0], draw[1]), "same seed, different samples: use the rng passed in"
    assert not np.allclose(draw[0], draw[2]), "different seeds gave the same samples"
    state = np.array([-0.8, 0.6, 0.0, 0.0])
    first, second = (submission.random_shooting(puck_model, state, np.random.default_rng(7),
                                                LOW, HIGH, H, K, 1.0)[0] for _ in range(2))
    assert np.array_equal(first, second), "same seed, different decisions"


@pytest.mark.points(2)
def test_evaluate_matches_reference(submission, reference):
    rng = np.random.default_rng(2)
    for seed in range(4):
        model = linear_model(seed)
        state = rng.normal(size=3)
        seqs = rng.uniform(-1, 1, size=(32, 6, 2))
        got_r, got_c = call_unchanged(submission.evaluate_sequences, model, state, seqs)
        ref_r, ref_c = reference.evaluate_sequences(model, state, seqs)
        assert np.shape(got_r) == (32,) and np.shape(got_c) == (32,), "expected [K] each"
        np.testing.assert_allclose(got_r, ref_r, rtol=1e-4, atol=1e-4, err_msg="returns J_r")
        np.testing.assert_allclose(got_c, ref_c, rtol=1e-4, atol=1e-4, err_msg="costs J_c")


@pytest.mark.points(1)
def test_model_called_once_per_step(submission, reference):
    model = CountingModel(puck_model)
    seqs = np.random.default_rng(3).uniform(LOW, HIGH, size=(K, H, 2))
    submission.evaluate_sequences(model, np.zeros(4), seqs)
    assert len(model.calls) == H, (f"model called {len(model.calls)} times for H = {H}: call it "
                                   "once per step with all K sequences as one batch")
    assert all(s == (K, 4) and a == (K, 2) for s, a in model.calls), model.calls[:3]


@pytest.mark.points(2)
def test_decision_takes_first_action_of_best(submission, reference):
    for seed, state in enumerate((np.array([-0.8, 0.6, 0.0, 0.0]), np.array([0.5, -0.5, 0.3, 0.2]),
                                  np.array([-1.0, 0.0, 0.0, 0.0]))):
        check_decision(submission, reference, state, cost_penalty=1.0, seed=10 + seed)


@pytest.mark.points(1)
def test_decision_respects_cost_penalty(submission, reference):
    state = np.array([-0.2, 0.0, 0.6, 0.0])            # heading straight into the hazard
    ref_r, ref_c = check_decision(submission, reference, state, cost_penalty=5.0, seed=20)
    greedy = int(np.argmax(ref_r))                      # what ignoring the cost would pick
    assert ref_c[greedy] > 0.5, "grader self-check: the highest-return plan should be costly"
