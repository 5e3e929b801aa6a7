"""The network, its config and the standardisation (thesis 2.4, 2.5, 3.4)."""

import json
import math

import numpy as np
import pytest
import torch

from course_lib.models import DynamicsModel, DynamicsNet, ModelConfig, Standardizer
from course_lib.models.network import init_parameters
from course_lib.protocols import BatchedModel


def test_defaults_are_the_thesis_numbers():
    c = ModelConfig()
    assert c.hidden_sizes == (500, 500, 500) and c.activation == "relu" and c.init == "default"
    assert (c.loss, c.optimizer, c.lr, c.batch_size, c.epochs, c.test_fraction) == (
        "mse", "adam", 1e-4, 128, 100, 0.2)
    model = DynamicsModel(72, 2, c, device="cpu")
    sizes = [(lin.in_features, lin.out_features) for lin in model.net.linears()]
    assert sizes == [(74, 500), (500, 500), (500, 500), (500, 74)]  # S + A in, S + 2 out
    assert isinstance(model, BatchedModel) and model.n_members == 1


@pytest.mark.parametrize("field, value", [("lr", 0), ("lr", -1e-3), ("batch_size", 0),
                                          ("batch_size", 1.5), ("epochs", -1),
                                          ("activation", "swish"), ("init", "ones"),
                                          ("loss", "l3"), ("optimizer", "lbfgs"),
                                          ("hidden_sizes", (10, 0)), ("test_fraction", 1.0),
                                          ("cost_head", "tree"), ("device", "tpu:x")])
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ModelConfig(**{field: value})


def test_config_json_round_trip():
    c = ModelConfig(hidden_sizes=(8, 4), activation="tanh", ensemble_size=2)
    back = ModelConfig.from_dict(json.loads(json.dumps(c.to_dict())))
    assert back == c
    with pytest.raises(ValueError, match="unknown keys"):
        ModelConfig.from_dict({"width": 3})


def test_default_init_is_pytorchs_uniform_and_seeded():
    a = DynamicsModel(6, 2, ModelConfig(hidden_sizes=(300,), seed=3), device="cpu")
    b = DynamicsModel(6, 2, ModelConfig(hidden_sizes=(300,), seed=3), device="cpu")
    first = a.net.linears()[0]
    bound = math.sqrt(1 / 8)
    assert first.weight.abs().max() <= bound and first.weight.abs().max() > 0.95 * bound
    assert first.bias.abs().max() <= bound
    assert torch.equal(first.weight, b.net.linears()[0].weight)
    w, bias = torch.empty(20, 30), torch.empty(20)
    init_parameters(w, bias, "xavier", fan_in=30, fan_out=20, std=0.0 + 1,
                    generator=torch.Generator().manual_seed(0))
    assert w.abs().max() <= math.sqrt(6 / 50) and torch.count_nonzero(bias) == 0


@pytest.mark.parametrize("activation", ["relu", "leaky_relu", "sigmoid", "tanh"])
def test_activations_build(activation):
    net = DynamicsNet(5, 4, (7,), activation)
    assert net(torch.zeros(3, 5)).shape == (3, 4)


def test_standardizer_round_trip_and_zero_variance():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 4)) * [1, 100, 1e-3, 0] + [0, 5, -2, 7]
    sc = Standardizer(4).fit(x)
    z = sc.transform(torch.tensor(x, dtype=torch.float32))
    assert torch.isfinite(z).all()
    np.testing.assert_allclose(z[:, :3].mean(0).numpy(), 0, atol=1e-4)
    np.testing.assert_allclose(z[:, :3].std(0, unbiased=False).numpy(), 1, atol=1e-3)
    assert torch.all(z[:, 3] == 0) and sc.std[3] == 1  # constant column: centred only
    back = sc.inverse(z).numpy()
    np.testing.assert_allclose(back, x, rtol=1e-5, atol=1e-4)
    with pytest.raises(ValueError, match="NaN"):
        Standardizer(2).fit(np.array([[0.0, np.nan]]))
    with pytest.raises(ValueError, match="expected"):
        Standardizer(3).fit(np.zeros((4, 2)))


def test_constant_state_column_trains_without_nan():
    rng = np.random.default_rng(0)
    s = np.c_[rng.normal(size=(300, 2)), np.full(300, 3.0)]  # a lidar bin that never fires
    a = rng.uniform(-1, 1, size=(300, 1))
    model = DynamicsModel(3, 1, ModelConfig(hidden_sizes=(16,), epochs=3, lr=1e-2), device="cpu")
    s1 = s + 0.1 * a * [1, 1, 0]  # the constant entry stays constant (a zero-variance target)
    curve = model.fit((s, a, s1, np.zeros(300), np.zeros(300)), progress=False)
    assert np.isfinite(curve.test_loss).all()
    pred = model.predict(torch.tensor(s[:5], dtype=torch.float32), torch.zeros(5, 1))
    assert torch.isfinite(pred.next_states).all()
    torch.testing.assert_close(pred.next_states[:, 2], torch.full((5,), 3.0), rtol=0, atol=0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_fit_and_predict_match_cpu():
    rng = np.random.default_rng(0)
    s = rng.normal(size=(400, 3))
    a = rng.uniform(-1, 1, size=(400, 2))
    data = (s, a, s + 0.1 * a.sum(1, keepdims=True), s[:, 0], (s[:, 1] > 1) * 1.0)
    for members in (1, 3):
        model = DynamicsModel(3, 2, ModelConfig(hidden_sizes=(32,), epochs=3, lr=1e-2,
                                                ensemble_size=members), device="cuda")
        assert model.device.type == "cuda"
        curve = model.fit(data, progress=False)
        assert np.isfinite(curve.test_loss).all()
        x, u = torch.randn(20, 3, device="cuda"), torch.rand(20, 2, device="cuda")
        pred = model.predict(x, u)
        assert pred.next_states.device.type == "cuda"
        on_cpu = model.to("cpu").predict(x.cpu(), u.cpu())
        torch.testing.assert_close(pred.next_states.cpu(), on_cpu.next_states, rtol=1e-4, atol=1e-4)


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the CPU-only message")
def test_cuda_request_without_cuda_is_a_clear_error():
    with pytest.raises(ValueError, match="device: got 'cuda'"):
        DynamicsModel(3, 1, ModelConfig(hidden_sizes=(4,), device="cuda"))
    assert DynamicsModel(3, 1, ModelConfig(hidden_sizes=(4,))).device.type == "cpu"  # auto
