"""Returns the loss of the last mini-batch instead of the epoch's mean.
FAILS: test_train_epoch_returns_the_mean_loss, test_train_epoch_matches_reference
PASSES: test_forward_matches_reference_for_each_activation, test_one_epoch_lowers_the_loss
"""

import torch
from torch import nn

ACTIVATIONS = {"relu": nn.ReLU, "leaky_relu": nn.LeakyReLU, "sigmoid": nn.Sigmoid, "tanh": nn.Tanh}


class DynamicsNetwork(nn.Module):
    def __init__(self, in_dim, out_dim, hidden_sizes=(500, 500, 500), activation="relu"):
        super().__init__()
        layers, width = [], in_dim
        for h in hidden_sizes:
            layers += [nn.Linear(width, h), ACTIVATIONS[activation]()]
            width = h
        layers.append(nn.Linear(width, out_dim))
        self.layers = nn.Sequential(*layers)

    def forward(self, x):
        return self.layers(x)


def train_epoch(net, optimizer, x, y, batch_size, generator):
    perm = torch.randperm(len(x), generator=generator)
    for b in range(0, len(x), batch_size):
        idx = perm[b:b + batch_size]
        loss = ((net(x[idx]) - y[idx]) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return loss.item()
