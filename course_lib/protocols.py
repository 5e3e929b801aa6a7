"""The small interfaces that let the layers meet without knowing each other (docs/design.md,
"Layers"; the model's contract: "Contracts", "Model"). `BatchedModel` is the only view a
planner has of a model: a learned network, an ensemble, or a teaching CMDP's exact
dynamics all implement it, so the same planner runs on each.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import torch


class Prediction(NamedTuple):
    """One batched prediction: next_states ``[N, S]``, rewards ``[N]``, costs ``[N]``
    (an ensemble of E members: ``[E, N, S]``, ``[E, N]``, ``[E, N]``)."""

    next_states: torch.Tensor
    rewards: torch.Tensor
    costs: torch.Tensor


@runtime_checkable
class BatchedModel(Protocol):
    """s_{t+1}, r_t, c_t = model(s_t, a_t) for a batch (thesis 1.2, eq. 5).

    ``predict`` takes raw (unstandardised) float32 tensors on ``device``: states ``[N, S]``
    (or ``[E, N, S]`` for an ensemble, one batch per member) and actions ``[N, A]`` (or
    ``[E, N, A]``), and returns a `Prediction`. ``n_members`` is 1 for a single model.
    Costs are expected costs: for a classifier head, the probability of cost 1.
    """

    state_dim: int
    action_dim: int
    n_members: int
    device: torch.device

    def predict(self, states: torch.Tensor, actions: torch.Tensor) -> Prediction: ...
