"""Grader for exercise 6 (the dynamics network and one training epoch): compared with the
reference's network and its training epoch (bit for bit where the seeds agree), and checked
for shapes, parameter counts, the activation in use, learning and determinism.

The student's network lives in the submission's process: the grader reads its weights with
``state_dict()``, sets them with ``load_state_dict`` and calls it on tensors. Networks the
grader trains with the student's ``train_epoch`` are plain ``nn.Sequential`` copies of the
reference's layers, put in that process and read back after the epoch."""

import copy

import pytest
import torch

from course_lib.grading.checks import call_unchanged, fetch, put, same

CONFIGS = [(6, 4, (8,), "relu"), (5, 7, (16, 16, 16), "tanh"), (3, 3, (4, 9), "sigmoid"),
           (4, 6, (10, 10), "leaky_relu")]


def weights(state):
    """The (weight, bias) pairs of the linear layers in a state_dict, in order."""
    tensors = list(state.values())
    pairs = [(w, b) for w, b in zip(tensors, tensors[1:], strict=False)
             if w.dim() == 2 and b.dim() == 1 and b.shape[0] == w.shape[0]]
    return pairs


def shapes(state):
    return [(w.shape[1], w.shape[0]) for w, _ in weights(state)]


def n_params(state):
    return sum(t.numel() for t in state.values())


def problem(seed, n=100, in_dim=5, out_dim=3):
    """Standardised-looking inputs and a smooth nonlinear target."""
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, in_dim, generator=g)
    w = torch.randn(in_dim, out_dim, generator=g)
    return x, torch.tanh(x @ w) + 0.1 * torch.randn(n, out_dim, generator=g)


def reference_net(reference, seed, in_dim=5, out_dim=3, hidden=(32, 32)):
    """The reference's layers (a plain nn.Sequential, so it can cross to the submission)."""
    torch.manual_seed(seed)
    return reference.DynamicsNetwork(in_dim, out_dim, hidden, "relu").layers


def train_remote(submission, net, make_optimizer, x, y, batch, seed):
    """The student's train_epoch on a copy of ``net`` in the submission's process; returns
    the epoch's loss and the copy's weights after it."""
    net = copy.deepcopy(net)
    remote_net, remote_opt = put(submission, net, make_optimizer(net.parameters()))
    loss = submission.train_epoch(remote_net, remote_opt, x, y, batch,
                                  torch.Generator().manual_seed(seed))
    return loss, remote_net.state_dict()


@pytest.mark.points(2)
def test_layers_and_parameter_count(submission, reference):
    for in_dim, out_dim, hidden, act in [*CONFIGS, (5, 3, None, None)]:
        args = (in_dim, out_dim) if hidden is None else (in_dim, out_dim, hidden, act)
        got = submission.DynamicsNetwork(*args).state_dict()
        want = reference.DynamicsNetwork(*args).state_dict()
        what = "the defaults (3 hidden layers of 500)" if hidden is None else f"hidden_sizes={hidden}"
        assert shapes(got) == shapes(want), (
            f"{what}: linear layers (in, out) {shapes(got)}, expected {shapes(want)}")
        assert n_params(got) == n_params(want), (
            f"{n_params(got)} parameters, expected {n_params(want)} for {what}")


@pytest.mark.points(3)
def test_forward_matches_reference_for_each_activation(submission, reference):
    x = torch.randn(25, 6, generator=torch.Generator().manual_seed(0))
    for act in ("relu", "tanh", "sigmoid", "leaky_relu"):
        torch.manual_seed(1)
        ref = reference.DynamicsNetwork(6, 4, (12, 12), act)
        net = submission.DynamicsNetwork(6, 4, (12, 12), act)
        mine, theirs = net.state_dict(), weights(ref.state_dict())
        assert len(weights(mine)) == len(theirs), "wrong number of linear layers"
        keys = list(mine)                              # same weights in both networks
        assert len(keys) == 2 * len(theirs), f"parameters {keys}: expected only the linear layers'"
        net.load_state_dict(dict(zip(keys, [t for pair in theirs for t in pair], strict=True)))
        out = call_unchanged(net, x)
        with torch.no_grad():
            want = ref(x)
        assert out.shape == (25, 4), f"output shape {tuple(out.shape)}, expected (25, 4)"
        torch.testing.assert_close(out.detach(), want, rtol=1e-5, atol=1e-6, msg=(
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
        got, state = train_remote(submission, net, make, x, y, batch, 4)
        want = reference.train_epoch(twin, make(twin.parameters()), x, y, batch,
                                     torch.Generator().manual_seed(4))
        assert isinstance(got, float), f"return a float (use loss.item()), got {type(got)}"
        assert got == pytest.approx(want, rel=1e-5), f"{opt_name}: epoch loss {got}, expected {want}"
        for (name, p), q in zip(state.items(), twin.state_dict().values(), strict=True):
            torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6, msg=(
                f"{opt_name}: {name} after one epoch differs from the reference's (clear "
                "the gradients before each backward pass; visit the rows in the "
                "randperm order)"))


@pytest.mark.points(1)
def test_train_epoch_returns_the_mean_loss(submission, reference):
    x, y = problem(5, n=90)
    net = reference_net(reference, 6)
    with torch.no_grad():
        full = float(((net(x) - y) ** 2).mean())
    got, state = train_remote(submission, net, lambda p: torch.optim.SGD(p, lr=0.0), x, y, 40, 0)
    assert got == pytest.approx(full, rel=1e-5), (   # lr 0: nothing moves
        f"with lr = 0 the epoch's mean loss should be the MSE over all rows, {full:.6f}; got "
        f"{got:.6f} (weight each batch by its size; 90 rows in batches of 40 leave one of 10)")
    x2, y2 = problem(5, n=64)
    full2 = float(((net(x2) - y2) ** 2).mean().detach())
    got2, _ = train_remote(submission, net, lambda p: torch.optim.SGD(p, lr=0.0), x2, y2, 16, 0)
    assert got2 == pytest.approx(full2, rel=1e-5), (
        f"64 rows in batches of 16: epoch loss {got2:.6f}, expected {full2:.6f}")


@pytest.mark.points(1)
def test_one_epoch_lowers_the_loss(submission, reference):
    x, y = problem(7, n=256)
    net = reference_net(reference, 8)
    with torch.no_grad():
        before = float(((net(x) - y) ** 2).mean())
    refs = put(submission, x, y)
    _, state = train_remote(submission, net, lambda p: torch.optim.Adam(p, lr=1e-2), *refs, 16, 9)
    assert same(fetch(refs[0]), x) and same(fetch(refs[1]), y), \
        "train_epoch changed x or y in place: leave the data as it was"
    net.load_state_dict(state)
    with torch.no_grad():
        after = float(((net(x) - y) ** 2).mean())
    assert after < 0.8 * before, f"MSE {before:.4f} before the epoch, {after:.4f} after"


@pytest.mark.points(1)
def test_train_epoch_is_seeded(submission, reference):
    x, y = problem(10)
    results = []
    for seed in (11, 11, 12):
        net = reference_net(reference, 13)
        loss, state = train_remote(submission, net, lambda p: torch.optim.SGD(p, lr=0.1), x, y,
                                   8, seed)
        results.append((loss, torch.cat([p.reshape(-1) for p in state.values()])))
    assert results[0][0] == results[1][0] and torch.equal(results[0][1], results[1][1]), \
        "same generator seed, different results: take the batch order from the generator"
    assert not torch.equal(results[0][1], results[2][1]), \
        "different generator seeds gave the same weights: shuffle the rows with randperm"
