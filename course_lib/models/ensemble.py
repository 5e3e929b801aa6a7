"""An ensemble of E dynamics networks evaluated in one batched call (thesis future work, 4.2).

The members' weights are stacked as ``[E, in, out]``, so one ``torch.baddbmm`` per layer
evaluates every member on its own batch, with no Python loop; their disagreement measures
the model's uncertainty where data is scarce (`DynamicsModel.uncertainty`).
"""

from __future__ import annotations

import torch
from torch import nn

from course_lib.models.network import DynamicsNet, init_parameters, make_activation
from course_lib.validation import check_int, check_positive


class EnsembleLinear(nn.Module):
    """E independent linear layers, y_e = x_e W_e + b_e, computed as one batched matmul."""

    def __init__(self, n_members: int, in_features: int, out_features: int):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(n_members, in_features, out_features))
        self.bias = nn.Parameter(torch.empty(n_members, 1, out_features))
        self.in_features, self.out_features = in_features, out_features

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # x: [E, N, in] -> [E, N, out]; a shared [N, in] batch broadcasts to all members.
        if x.dim() == 2:
            return torch.matmul(x, self.weight) + self.bias
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleNet(nn.Module):
    """E copies of the `DynamicsNet` architecture with stacked weights: ``forward`` takes
    ``[N, in]`` (one batch for all) or ``[E, N, in]`` (one per member) -> ``[E, N, out]``;
    member e computes exactly what a `DynamicsNet` with its weights does (`member`)."""

    def __init__(self, n_members: int, in_dim: int, out_dim: int,
                 hidden_sizes=(500, 500, 500), activation: str = "relu"):
        super().__init__()
        check_positive("n_members", n_members, integer=True)
        sizes = [in_dim, *hidden_sizes, out_dim]
        layers: list[nn.Module] = []
        for i in range(len(sizes) - 1):
            layers.append(EnsembleLinear(n_members, sizes[i], sizes[i + 1]))
            if i < len(sizes) - 2:
                layers.append(make_activation(activation))
        self.layers = nn.Sequential(*layers)
        self.n_members, self.in_dim, self.out_dim = n_members, in_dim, out_dim
        self.hidden_sizes, self.activation = tuple(hidden_sizes), activation

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)

    def linears(self) -> list[EnsembleLinear]:
        """The stacked linear layers, input first."""
        return [m for m in self.layers if isinstance(m, EnsembleLinear)]

    def reset_parameters(self, scheme: str, generator: torch.Generator, std: float = 0.01) -> None:
        """Initialise each member independently with the same scheme (`init_parameters`)."""
        for lin in self.linears():
            for e in range(self.n_members):
                # each member's slice is filled as an nn.Linear weight [out, in] would be
                w = torch.empty(lin.out_features, lin.in_features)
                b = torch.empty(lin.out_features)
                init_parameters(w, b, scheme, fan_in=lin.in_features, fan_out=lin.out_features,
                                std=std, generator=generator)
                with torch.no_grad():
                    lin.weight[e].copy_(w.T)
                    lin.bias[e, 0].copy_(b)

    def member(self, e: int) -> DynamicsNet:
        """Member e as a stand-alone `DynamicsNet` (a copy of its weights)."""
        e = check_int("e", e, 0, self.n_members - 1)
        net = DynamicsNet(self.in_dim, self.out_dim, self.hidden_sizes, self.activation)
        with torch.no_grad():
            for src, dst in zip(self.linears(), net.linears(), strict=True):
                dst.weight.copy_(src.weight[e].T)
                dst.bias.copy_(src.bias[e, 0])
        return net.to(self.linears()[0].weight.device)
