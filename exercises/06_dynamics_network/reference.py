"""Reference for exercise 6, from the library: `course_lib.models.DynamicsNet` and the
mini-batch epoch of `course_lib.models.training.fit` (MSE loss, one random order per epoch,
contiguous slices, zero_grad / backward / step)."""

import torch

from course_lib.models import DynamicsNet

__all__ = ["DynamicsNetwork", "train_epoch"]


class DynamicsNetwork(DynamicsNet):
    """The library's MLP under the exercise's name and signature."""

    def __init__(self, in_dim, out_dim, hidden_sizes=(500, 500, 500), activation="relu"):
        super().__init__(in_dim, out_dim, tuple(hidden_sizes), activation)


def train_epoch(net, optimizer, x, y, batch_size, generator):
    # the inner loop of training.fit for a single network and the "mse" loss
    n = len(x)
    net.train()
    perm = torch.randperm(n, generator=generator).to(x.device)
    xp, yp = x[perm], y[perm]
    col_sum = torch.zeros(y.shape[1], dtype=torch.float64, device=x.device)
    for b in range(0, n, batch_size):
        xb, yb = xp[b:b + batch_size], yp[b:b + batch_size]
        elem = (net(xb) - yb).square()
        loss = elem.mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        col_sum += elem.detach().sum(0)
    return float((col_sum / n).mean())
