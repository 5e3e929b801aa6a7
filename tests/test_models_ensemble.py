"""The ensemble (thesis future work 4.2): one batched call, bootstraps, disagreement."""

import numpy as np
import pytest
import torch

from course_lib.models import DynamicsModel, ModelConfig, ReplayBuffer
from course_lib.protocols import BatchedModel

S, A, E = 3, 2, 4



@pytest.fixture(scope="module")
def ensemble():
    rng = np.random.default_rng(0)
    s = rng.normal(size=(600, S))
    a = rng.uniform(-1, 1, size=(600, A))
    s1 = s + 0.1 * np.tanh(s) + 0.05 * a.sum(1, keepdims=True)
    buf = ReplayBuffer(S, A, 600)
    buf.add_episode(s, a, s1, s[:, 0], (s[:, 1] > 1).astype(float))
    model = DynamicsModel(S, A, ModelConfig(hidden_sizes=(32, 32), epochs=5, lr=3e-3,
                                            ensemble_size=E))
    model.fit(buf, progress=False)
    return model


def test_is_a_batched_model(ensemble):
    assert isinstance(ensemble, BatchedModel) and ensemble.n_members == E


def test_batched_call_equals_each_member_alone(ensemble):
    g = torch.Generator().manual_seed(0)
    s = torch.randn(50, S, generator=g)
    a = torch.rand(50, A, generator=g) * 2 - 1
    pred = ensemble.predict(s, a)
    assert pred.next_states.shape == (E, 50, S) and pred.rewards.shape == (E, 50)
    for e in range(E):
        alone = ensemble.member(e).predict(s, a)
        for x, y in zip(pred, alone, strict=True):
            torch.testing.assert_close(x[e], y, rtol=1e-5, atol=1e-6)
    # one batch per member ([E, N, S]) gives the same as the shared [N, S] batch
    per_member = ensemble.predict(s.expand(E, -1, -1).contiguous(), a)
    torch.testing.assert_close(per_member.next_states, pred.next_states, rtol=1e-5, atol=1e-6)


def test_members_differ_and_disagreement_is_exposed(ensemble):
    w = ensemble.net.linears()[0].weight
    assert not torch.equal(w[0], w[1])  # independent initialisation per member
    s = torch.zeros(10, S)
    u = ensemble.uncertainty(s, torch.zeros(10, A))
    assert u.shape == (10,) and (u > 0).all()
    far = ensemble.uncertainty(torch.full((10, S), 8.0), torch.zeros(10, A))
    assert far.mean() > u.mean()  # members disagree more far from the data


def test_bootstrap_differs_per_member():
    """With identical initial weights, only the bootstrap can make members differ."""
    rng = np.random.default_rng(1)
    s = rng.normal(size=(300, S))
    a = rng.uniform(-1, 1, size=(300, A))
    data = (s, a, s + 0.1 * a.sum(1, keepdims=True), s[:, 0], np.zeros(300))

    def fit(bootstrap):
        model = DynamicsModel(S, A, ModelConfig(hidden_sizes=(16,), epochs=2, lr=1e-2,
                                                ensemble_size=3, bootstrap=bootstrap))
        for lin in model.net.linears():  # same start for every member
            with torch.no_grad():
                lin.weight[:] = lin.weight[0]
                lin.bias[:] = lin.bias[0]
        model.fit(data, progress=False)
        return model.net.linears()[0].weight.detach()

    boot = fit(True)
    assert not torch.allclose(boot[0], boot[1]) and not torch.allclose(boot[1], boot[2])
    shared = fit(False)  # same rows, each in its own order: members still differ a little
    assert not torch.equal(shared[0], shared[1])


def test_wrong_member_count_is_rejected(ensemble):
    with pytest.raises(ValueError, match="expected 4"):
        ensemble.predict(torch.zeros(2, 5, S), torch.zeros(5, A))
