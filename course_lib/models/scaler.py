"""Standardisation of the network's inputs and targets (thesis 2.5.1 and 3.3): fitted with
scikit-learn's ``StandardScaler``, as the thesis does, then kept as torch buffers so the
planner's hot path standardises on the model's device without a numpy round trip.
"""

from __future__ import annotations

import numpy as np
import torch
from sklearn.preprocessing import StandardScaler
from torch import nn

MIN_STD = 1e-6


class Standardizer(nn.Module):
    """z = (x - mean) / std per column; ``mean``, ``std``, ``inverse_scale`` are buffers
    (they move with ``.to(device)`` and are saved in the model's ``state_dict``). A column
    that never changes in the training data (a lidar bin that never fires) is only centred
    (std below ``MIN_STD`` set to 1), and `inverse` maps it back to its constant whatever the
    network outputs (``inverse_scale`` 0): a target that never changed is predicted not to.
    """

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))
        self.register_buffer("inverse_scale", torch.ones(dim))
        self.dim = dim

    def fit(self, x: np.ndarray) -> Standardizer:
        """Fit the statistics on the rows of ``x`` ``[N, dim]`` (the training split only)."""
        x = np.asarray(x)
        if x.ndim != 2 or x.shape[1] != self.dim or x.shape[0] < 1:
            raise ValueError(f"x: got shape {x.shape}, expected [N >= 1, {self.dim}]")
        if not np.isfinite(x).all():
            raise ValueError("x: contains NaN or inf; expected finite numbers")
        sk = StandardScaler().fit(x.astype(np.float64))
        std = np.sqrt(sk.var_)
        constant = std < MIN_STD
        std = np.where(constant, 1.0, std)  # zero-variance guard
        self.mean.copy_(torch.as_tensor(sk.mean_, dtype=torch.float32))
        self.std.copy_(torch.as_tensor(std, dtype=torch.float32))
        self.inverse_scale.copy_(torch.as_tensor(np.where(constant, 0.0, std), dtype=torch.float32))
        return self

    def set_identity(self, column: int) -> None:
        """Leave one column unscaled (mean 0, std 1), e.g. a 0/1 label for a classifier."""
        self.mean[column], self.std[column], self.inverse_scale[column] = 0.0, 1.0, 1.0

    def transform(self, x: torch.Tensor) -> torch.Tensor:
        """Raw -> standardised."""
        return (x - self.mean) / self.std

    def inverse(self, z: torch.Tensor) -> torch.Tensor:
        """Standardised -> raw (constant columns -> their constant)."""
        return z * self.inverse_scale + self.mean

    def extra_repr(self) -> str:
        return f"dim={self.dim}"
