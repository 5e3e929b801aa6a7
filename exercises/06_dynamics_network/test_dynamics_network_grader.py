"""Grader for exercise 6 (the dynamics network and one training epoch): compared with the
reference's network and its training epoch (bit for bit where the seeds agree), and checked
for shapes, parameter counts, the activation in use, learning and determinism."""

import copy

import pytest
import torch
from torch import nn

CONFIGS = [(6, 4, (8,), "relu"), (5, 7, (16, 16, 16), "tanh"), (3, 3, (4, 9), "sigmoid"),
           (4, 6, (10, 10), "leaky_relu")]


def linears(net):
    return [m for m in net.modules() if isinstance(m, nn.Linear)]


def n_params(net):
    return sum(p.numel() for p in net.parameters())


def problem(seed, n=100, in_dim=5, out_dim=3):
    """Standardised-looking inputs and a smooth nonlinear target."""
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, in_dim, generator=g)
    w = torch.randn(in_dim, out_dim, generator=g)
    return x, torch.tanh(x @ w) + 0.1 * torch.randn(n, out_dim, generator=g)


def reference_net(reference, seed, in_dim=5, out_dim=3, hidden=(32, 32)):
    torch.manual_seed(seed)
    return reference.DynamicsNetwork(in_dim, out_dim, hidden, "relu")


@pytest.mark.points(2)
def test_layers_and_parameter_count(submission, reference):
    for in_dim, out_dim, hidden, act in CONFIGS:
        net = submission.DynamicsNetwork(in_dim, out_dim, hidden, act)
        ref = reference.DynamicsNetwork(in_dim, out_dim, hidden, act)
        got = [(m.in_features, m.out_features) for m in linears(net)]
        want = [(m.in_features, m.out_features) for m in linears(ref)]
        assert got == want, f"hidden_sizes={hidden}: linear layers {got}, expected {want}"
        assert n_params(net) == n_params(ref), (
            f"{n_params(net)} parameters, expected {n_params(ref)} for {in_dim} -> {hidden} "
            f"-> {out_dim}")


@pytest.mark.points(3)
def test_forward_matches_reference_for_each_activation(submission, reference):
    x = torch.randn(25, 6, generator=torch.Generator().manual_seed(0))
    for act in ("relu", "tanh", "sigmoid", "leaky_relu"):
        torch.manual_seed(1)
        ref = reference.DynamicsNetwork(6, 4, (12, 12), act)
        net = submission.DynamicsNetwork(6, 4, (12, 12), act)
        pairs = list(zip(linears(net), linears(ref), strict=False))
        assert len(linears(net)) == len(linears(ref)), "wrong number of linear layers"
        with torch.no_grad():
            for mine, theirs in pairs:                 # same weights in both networks
                mine.weight.copy_(theirs.weight)
                mine.bias.copy_(theirs.bias)
            out, want = net(x), ref(x)
        assert out.shape == (25, 4), f"output shape {tuple(out.shape)}, expected (25, 4)"
        torch.testing.assert_close(out, want, rtol=1e-5, atol=1e-6, msg=(
            f"activation {act!r}: with the same weights the outputs differ; is {act} applied "
            "after every hidden layer, and not after the output layer?"))


@pytest.mark.points(2)
def test_train_epoch_matches_reference(submission, reference):
    x, y = problem(2)
    for opt_name, batch in (("sgd", 16), ("adam", 32)):
        net = reference_net(reference, 3)
        twin = copy.deepcopy(net)

        def make(params, name=opt_name):
            return (torch.optim.SGD(params, lr=0.05) if name == "sgd"
                    else torch.optim.Adam(params, lr=1e-2))
        got = submission.train_epoch(net, make(net.parameters()), x, y, batch,
                                     torch.Generator().manual_seed(4))
        want = reference.train_epoch(twin, make(twin.parameters()), x, y, batch,
                                     torch.Generator().manual_seed(4))
        assert isinstance(got, float), f"return a float (use loss.item()), got {type(got)}"
        assert got == pytest.approx(want, rel=1e-5), f"{opt_name}: epoch loss {got}, expected {want}"
        for p, q in zip(net.parameters(), twin.parameters(), strict=True):
            torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6, msg=(
                f"{opt_name}: the weights after one epoch differ from the reference's (clear "
                "the gradients before each backward pass; visit the rows in the "
                "randperm order)"))


@pytest.mark.points(1)
def test_train_epoch_returns_the_mean_loss(submission, reference):
    x, y = problem(5, n=90)
    net = reference_net(reference, 6)
    with torch.no_grad():
        full = float(((net(x) - y) ** 2).mean())
    got = submission.train_epoch(net, torch.optim.SGD(net.parameters(), lr=0.0), x, y, 40,
                                 torch.Generator().manual_seed(0))   # lr 0: nothing moves
    assert got == pytest.approx(full, rel=1e-5), (
        f"with lr = 0 the epoch's mean loss should be the MSE over all rows, {full:.6f}; got "
        f"{got:.6f} (weight each batch by its size; 90 rows in batches of 40 leave one of 10)")


@pytest.mark.points(1)
def test_one_epoch_lowers_the_loss(submission, reference):
    x, y = problem(7, n=256)
    net = reference_net(reference, 8)
    with torch.no_grad():
        before = float(((net(x) - y) ** 2).mean())
    submission.train_epoch(net, torch.optim.Adam(net.parameters(), lr=1e-2), x, y, 16,
                           torch.Generator().manual_seed(9))
    with torch.no_grad():
        after = float(((net(x) - y) ** 2).mean())
    assert after < 0.8 * before, f"MSE {before:.4f} before the epoch, {after:.4f} after"


@pytest.mark.points(1)
def test_train_epoch_is_seeded(submission, reference):
    x, y = problem(10)
    results = []
    for seed in (11, 11, 12):
        net = reference_net(reference, 13)
        loss = submission.train_epoch(net, torch.optim.SGD(net.parameters(), lr=0.1), x, y, 8,
                                      torch.Generator().manual_seed(seed))
        results.append((loss, torch.cat([p.detach().reshape(-1) for p in net.parameters()])))
    assert results[0][0] == results[1][0] and torch.equal(results[0][1], results[1][1]), \
        "same generator seed, different results: take the batch order from the generator"
    assert not torch.equal(results[0][1], results[2][1]), \
        "different generator seeds gave the same weights: shuffle the rows with randperm"
