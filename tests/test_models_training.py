"""Learning a known system, determinism, warm start, the cost head, multi-step errors
(thesis 2.1, 2.5, 3.3-3.4)."""

import numpy as np
import pytest
import torch

from course_lib.models import DynamicsModel, ModelConfig, ReplayBuffer, multi_step_error

S, A = 4, 2
SMALL = dict(hidden_sizes=(64, 64), lr=3e-3, batch_size=128, epochs=25)



def linear_system(n_episodes=40, length=50, seed=0, unsafe_edge=1.0):
    """Trajectories of s' = s + 0.1 (M s + B a); r = -|s|^2; c = 1 when s_0 > unsafe_edge."""
    rng = np.random.default_rng(seed)
    M = np.array([[0, 1, 0, 0], [-1, -0.2, 0, 0], [0, 0, 0, 1], [0, 0, -0.5, -0.1]])
    B = np.array([[0, 0], [1, 0], [0, 0], [0, 1]])
    buf = ReplayBuffer(S, A, n_episodes * length)
    for _ in range(n_episodes):
        s = rng.normal(size=S)
        states, actions, nexts = [], [], []
        for _ in range(length):
            a = rng.uniform(-1, 1, size=A)
            s1 = s + 0.1 * (M @ s + B @ a)
            states.append(s), actions.append(a), nexts.append(s1)
            s = s1
        states, nexts = np.array(states), np.array(nexts)
        buf.add_episode(states, actions, nexts, -(nexts ** 2).sum(1),
                        (nexts[:, 0] > unsafe_edge).astype(float))
    return buf


@pytest.fixture(scope="module")
def data():
    return linear_system()


@pytest.fixture(scope="module")
def trained(data):
    model = DynamicsModel(S, A, ModelConfig(**SMALL, seed=1))
    return model, model.fit(data, progress=False)


def test_learns_linear_system(trained):
    model, curve = trained
    assert curve.n_train == 1600 and curve.n_test == 400  # the 80/20 split
    assert curve.test_state[-1] < 0.01  # standardised MSE; predicting the mean scores ~1
    assert curve.test_rmse_state[-1] < 0.2 * curve.baseline_rmse_state
    assert curve.test_loss[-1] < curve.test_loss[0]
    assert len(curve.epochs) == SMALL["epochs"] and curve.samples_per_s > 0


def test_delta_prediction_adds_back(trained, data):
    model, _ = trained
    t = data.arrays()
    s, a = torch.from_numpy(t.states[:64]), torch.from_numpy(t.actions[:64])
    pred = model.predict(s, a)
    with torch.no_grad():  # eq. 5 written out: s' = s + unstandardised delta
        out = model.target_scaler.inverse(model.net(model.input_scaler.transform(torch.cat([s, a], 1))))
    torch.testing.assert_close(pred.next_states, s + out[:, :S], rtol=0, atol=0)
    torch.testing.assert_close(pred.rewards, out[:, S], rtol=0, atol=0)
    np.testing.assert_allclose(pred.next_states.numpy(), t.next_states[:64], atol=0.05)
    ns, r, c = model.predict_numpy(t.states[0].astype(np.float64), t.actions[0])
    assert ns.shape == (S,) and r.shape == () and c.shape == ()
    np.testing.assert_allclose(ns, pred.next_states[0].numpy(), rtol=1e-6)


def test_same_seed_same_weights_and_curve(data):
    def run(seed):
        model = DynamicsModel(S, A, ModelConfig(**{**SMALL, "epochs": 3}, seed=seed))
        curve = model.fit(data, progress=False)
        return model, curve

    (m1, c1), (m2, c2), (_, c3) = run(5), run(5), run(6)
    for k, v in m1.state_dict().items():
        assert torch.equal(v, m2.state_dict()[k]), k
    assert c1.test_loss == c2.test_loss and c1.train_state == c2.train_state
    assert c1.test_loss != c3.test_loss


def test_warm_start_continues_from_current_weights(data):
    model = DynamicsModel(S, A, ModelConfig(**{**SMALL, "epochs": 4}))
    first = model.fit(data, progress=False)
    warm = model.fit(data, progress=False, warm_start=True)
    assert warm.train_loss[0] < first.train_loss[0] * 0.5
    cold = model.fit(data, progress=False, warm_start=False)
    assert cold.train_loss[0] > warm.train_loss[0] * 2


def test_zero_init_cannot_learn(data):
    """All-zero weights: hidden units stay identical (zero), only the output bias moves."""
    model = DynamicsModel(S, A, ModelConfig(**SMALL, init="zeros"))
    curve = model.fit(data, progress=False)
    assert curve.test_state[-1] > 0.9  # no better than predicting the mean delta
    for lin in model.net.linears()[:-1]:
        assert torch.count_nonzero(lin.weight) == 0 and torch.count_nonzero(lin.bias) == 0
    assert torch.count_nonzero(model.net.linears()[-1].weight) == 0


@pytest.mark.parametrize("option", [dict(activation="tanh", init="xavier"),
                                    dict(activation="leaky_relu", loss="huber", optimizer="rmsprop"),
                                    dict(activation="sigmoid", loss="mae"),
                                    dict(optimizer="sgd", lr=0.05),
                                    dict(init="normal", init_std=0.1, weight_decay=1e-4)])
def test_chapter_2_options_train(data, option):
    model = DynamicsModel(S, A, ModelConfig(**{**SMALL, "epochs": 6, **option}))
    curve = model.fit(data, progress=False)
    assert np.isfinite(curve.test_loss).all()
    assert curve.test_state[-1] < 0.6  # clearly better than the mean (about 1 standardised)


def test_classifier_cost_beats_trivial_on_rare_unsafe():
    buf = linear_system(n_episodes=60, unsafe_edge=1.6, seed=3)
    share = (buf.arrays().costs > 0).mean()
    assert 0.005 < share < 0.08  # imbalanced: few unsafe samples
    model = DynamicsModel(S, A, ModelConfig(**SMALL, cost_head="classifier"))
    curve = model.fit(buf, progress=False)
    # the trivial "always safe" classifier has recall 0 (and no precision to speak of)
    assert curve.n_unsafe_test > 0
    assert curve.cost_recall[-1] > 0.7 and curve.cost_precision[-1] > 0.3
    costs = model.predict(torch.from_numpy(buf.arrays().states), torch.from_numpy(buf.arrays().actions)).costs
    assert 0 <= costs.min() and costs.max() <= 1  # probabilities


def test_regression_cost_reports_precision_recall(trained):
    _, curve = trained
    assert 0 <= curve.cost_precision[-1] <= 1 and 0 <= curve.cost_recall[-1] <= 1
    assert len(curve.cost_recall) == len(curve.epochs)
    d = curve.to_dict()
    assert {"train_state", "train_reward", "train_cost", "test_rmse_state"} <= set(d)


def test_multi_step_error_compounds(trained, data):
    model, _ = trained
    err = multi_step_error(model, data, horizon=8, n_starts=100)
    assert err.shape == (8,) and err[-1] > err[0]
    assert multi_step_error(model, data, horizon=3, per_dim=True).shape == (3, S)
    with pytest.raises(ValueError, match="horizon"):
        multi_step_error(model, data, horizon=51)


def test_bad_input_errors(trained, data):
    model, _ = trained
    with pytest.raises(ValueError, match=r"states: got shape \(3, 5\)"):
        model.predict(torch.zeros(3, 5), torch.zeros(3, A))
    with pytest.raises(ValueError, match="actions"):
        model.predict(torch.zeros(3, S), torch.zeros(3, 7))
    with pytest.raises(ValueError, match="float32"):
        model.predict(torch.zeros(3, S, dtype=torch.float64), torch.zeros(3, A))
    with pytest.raises(ValueError, match="torch tensors"):
        model.predict(np.zeros((3, S)), np.zeros((3, A)))
    t = data.arrays()
    bad = t.states.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match="states: contains NaN"):
        model.fit((bad, t.actions, t.next_states, t.rewards, t.costs), epochs=1, progress=False)
    with pytest.raises(ValueError, match="got 1 transitions"):
        model.fit((t.states[:1], t.actions[:1], t.next_states[:1], t.rewards[:1], t.costs[:1]),
                  epochs=1, progress=False)
    with pytest.raises(ValueError, match="epochs: got 0"):
        model.fit(data, epochs=0, progress=False)
    with pytest.raises(ValueError, match=r"states: got shape \(2000, 3\)"):
        model.fit((t.states[:, :3], t.actions, t.next_states, t.rewards, t.costs), progress=False)


def test_progress_bar_can_be_on_or_off(data, capsys):
    model = DynamicsModel(S, A, ModelConfig(hidden_sizes=(8,), epochs=2))
    model.fit(data, progress=True)
    assert "fit" in capsys.readouterr().err
    model.fit(data, progress=False)
    assert capsys.readouterr().err == ""
