"""Loops over range(len(hidden_sizes) - 1), so the last hidden layer goes missing.
FAILS: test_layers_and_parameter_count, test_forward_matches_reference_for_each_activation
PASSES: test_train_epoch_matches_reference
"""

import torch
from torch import nn

ACTIVATIONS = {"relu": nn.ReLU, "leaky_relu": nn.LeakyReLU, "sigmoid": nn.Sigmoid, "tanh": nn.Tanh}


class DynamicsNetwork(nn.Module):
    def __init__(self, in_dim, out_dim, hidden_sizes=(500, 500, 500), activation="relu"):
        super().__init__()
        layers, width = [], in_dim
        for i in range(len(hidden_sizes) - 1):
            layers += [nn.Linear(width, hidden_sizes[i]), ACTIVATIONS[activation]()]
            width = hidden_sizes[i]
        layers.append(nn.Linear(width, out_dim))
        self.layers = nn.Sequential(*layers)

    def forward(self, x):
        return self.layers(x)


def train_epoch(net, optimizer, x, y, batch_size, generator):
    perm = torch.randperm(len(x), generator=generator)
    total = 0.0
    for b in range(0, len(x), batch_size):
        idx = perm[b:b + batch_size]
        loss = ((net(x[idx]) - y[idx]) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        total += loss.item() * len(idx)
    return total / len(x)

