"""Exercise 6: the dynamics network and one epoch of training (thesis 2.3-2.5, 3.4).

The learned model is a multilayer perceptron f_theta from standardised (s, a) to
standardised (delta s, r, c); the thesis uses 3 hidden layers of 500 ReLU units, trained
with Adam on the mean squared error in mini-batches of 128. Fill in the class and the
function.

``train_epoch`` changes the network's weights (that is its job) but not ``x`` or ``y``.

Run `pytest exercises/06_dynamics_network` to grade this file.
"""

import torch
from torch import nn

ACTIVATIONS = ("relu", "leaky_relu", "sigmoid", "tanh")


class DynamicsNetwork(nn.Module):
    """MLP in_dim -> hidden_sizes[0] -> ... -> hidden_sizes[-1] -> out_dim (thesis 2.3, 2.5.2).

    Every hidden layer is an ``nn.Linear`` followed by the activation named by ``activation``
    (one of ACTIVATIONS, section 2.4); the output layer is linear (no activation), because
    the targets are standardised real numbers of either sign.
    Build the layers in the order they are applied; ``nn.Sequential`` is the simplest.
    """

    def __init__(self, in_dim: int, out_dim: int, hidden_sizes=(500, 500, 500),
                 activation: str = "relu"):
        super().__init__()
        raise NotImplementedError("DynamicsNetwork.__init__")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: [N, in_dim] -> [N, out_dim]."""
        raise NotImplementedError("DynamicsNetwork.forward")


def train_epoch(net: nn.Module, optimizer: torch.optim.Optimizer, x: torch.Tensor,
                y: torch.Tensor, batch_size: int, generator: torch.Generator) -> float:
    """One epoch of mini-batch training on the mean squared error (thesis 2.5.3-2.5.4, eq. 16).

    x: [N, in_dim], y: [N, out_dim]. Visit the rows once, in the order
    ``torch.randperm(N, generator=generator)``, in consecutive batches of ``batch_size`` (the
    last one may be smaller). For each batch: the loss is the mean of (net(x_b) - y_b)**2
    over all its entries; clear the old gradients, backpropagate, take an optimizer step.
    Returns the epoch's mean loss as a float: the batch losses (before their steps)
    averaged with weights proportional to the batch sizes.
    Hint (thesis 2.5.4): PyTorch *adds* new gradients to the old ones unless they are cleared.
    """
    raise NotImplementedError("train_epoch")
