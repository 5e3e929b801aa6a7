"""Reference for exercise 6: the dynamics network and one epoch of mini-batch training
(thesis 2.3-2.5, 3.4), in plain torch.

f_theta is a multilayer perceptron: a linear layer per hidden size, each followed by the
chosen activation, and a linear output layer for the standardised (delta s, r, c). One
epoch visits the rows once in a seeded random order, in consecutive mini-batches, and for
each takes an optimizer step on the mean squared error.
`tests/test_exercise_references.py` holds these against `course_lib.models.DynamicsNet` and
`course_lib.models.train_epoch`.
"""

import torch
from torch import nn

__all__ = ["DynamicsNetwork", "train_epoch"]

ACTIVATIONS = ("relu", "leaky_relu", "sigmoid", "tanh")
_LAYERS = {"relu": nn.ReLU, "leaky_relu": nn.LeakyReLU, "sigmoid": nn.Sigmoid, "tanh": nn.Tanh}


class DynamicsNetwork(nn.Module):
    """MLP in_dim -> hidden_sizes -> out_dim, the activation after every hidden layer."""

    def __init__(self, in_dim, out_dim, hidden_sizes=(500, 500, 500), activation="relu"):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation: got {activation!r}, expected one of {ACTIVATIONS}")
        sizes = [in_dim, *hidden_sizes]
        layers = []
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            layers += [nn.Linear(fan_in, fan_out), _LAYERS[activation]()]
        layers.append(nn.Linear(sizes[-1], out_dim))     # no activation: targets of either sign
        self.layers = nn.Sequential(*layers)

    def forward(self, x):
        return self.layers(x)                            # [N, in_dim] -> [N, out_dim]


def train_epoch(net, optimizer, x, y, batch_size, generator):
    """One epoch of MSE training in randperm order; returns the row-weighted mean loss."""
    n = x.shape[0]
    if y.shape[0] != n:
        raise ValueError(f"x, y: got {n} and {y.shape[0]} rows, expected the same number")
    if batch_size < 1:
        raise ValueError(f"batch_size: got {batch_size!r}, expected an integer >= 1")
    order = torch.randperm(n, generator=generator)
    total = 0.0
    for start in range(0, n, batch_size):
        rows = order[start:start + batch_size]           # the last batch may be smaller
        loss = ((net(x[rows]) - y[rows]) ** 2).mean()
        optimizer.zero_grad()                            # gradients add up unless cleared
        loss.backward()
        optimizer.step()
        total += loss.item() * len(rows)                 # weight by the batch's size
    return total / n
