"""Reference for exercise 6, from the library: `course_lib.models.DynamicsNet` and the
mini-batch epoch of `course_lib.models.training.fit` (MSE loss, one random order per epoch,
contiguous slices, zero_grad / backward / step)."""

from course_lib.models import DynamicsNet, training

__all__ = ["DynamicsNetwork", "train_epoch"]


class DynamicsNetwork(DynamicsNet):
    """The library's MLP under the exercise's name and signature."""

    def __init__(self, in_dim, out_dim, hidden_sizes=(500, 500, 500), activation="relu"):
        super().__init__(in_dim, out_dim, tuple(hidden_sizes), activation)


def train_epoch(net, optimizer, x, y, batch_size, generator):
    # the library's epoch (the one `training.fit` runs), with its default squared error
    return float(training.train_epoch(net, optimizer, x, y, batch_size, generator).mean())
