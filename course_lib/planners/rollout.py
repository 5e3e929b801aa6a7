"""One batched rollout: K action sequences pushed through the model together (thesis 1.4).

Every planner evaluates its candidates here. The K sequences (and, for an ensemble, all E
members) advance one step per ``model.predict`` call, so the Python loop runs over the
horizon H only; the batch does the rest. The shape comments are the contract:

    state      [S]            the observed s_t, shared by every candidate
    actions    [K, H, A]      the candidate sequences a_{t:t+H}
    states     [E, K, S]      the predicted s_{t+j}, one row per member and candidate
    rewards    [E, K, H]      predicted r_{t+j}
    costs      [E, K, H]      predicted c_{t+j}
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from course_lib.protocols import BatchedModel


class Rollout(NamedTuple):
    """Predicted rewards and costs ``[E, K, H]``; ``states`` ``[E, K, H+1, S]`` if kept;
    ``final`` ``[E, K, S]``, the predicted s_{t+H} (where a terminal value is read)."""

    rewards: torch.Tensor
    costs: torch.Tensor
    states: torch.Tensor | None
    final: torch.Tensor | None = None


def as_state(model: BatchedModel, state) -> torch.Tensor:
    """The observed state as a float32 ``[S]`` tensor on the model's device, checked."""
    s = state if torch.is_tensor(state) else torch.from_numpy(np.asarray(state, np.float32))
    s = s.to(device=model.device, dtype=torch.float32)
    if s.shape != (model.state_dim,):
        raise ValueError(f"state: got shape {tuple(s.shape)}, expected ({model.state_dim},) "
                         "to match model.state_dim")
    if not torch.isfinite(s).all():
        raise ValueError("state: contains NaN or infinite entries; expected finite numbers")
    return s


@torch.no_grad()
def rollout(model: BatchedModel, state, actions: torch.Tensor, *,
            keep_states: bool = False) -> Rollout:
    """Predict H steps ahead for K sequences at once, one ``predict`` call per step (eq. 5).

    ``actions`` is ``[K, H, A]`` on the model's device. For an ensemble every member rolls
    out every sequence from the same start state, so the members' disagreement along a
    sequence is visible in the result.
    """
    s0 = as_state(model, state)
    if actions.ndim != 3 or actions.shape[-1] != model.action_dim:
        raise ValueError(f"actions: got shape {tuple(actions.shape)}, expected [K, H, "
                         f"{model.action_dim}] to match model.action_dim")
    n_samples, horizon, _ = actions.shape
    n_members = int(model.n_members)
    actions = actions.to(device=model.device, dtype=torch.float32)

    states = s0.expand(n_members, n_samples, model.state_dim)            # [E, K, S]
    rewards = torch.empty(n_members, n_samples, horizon, device=model.device)
    costs = torch.empty(n_members, n_samples, horizon, device=model.device)
    path = [states] if keep_states else None
    for j in range(horizon):
        a = actions[:, j].expand(n_members, n_samples, model.action_dim)  # [E, K, A]
        if n_members == 1:
            pred = model.predict(states[0], a[0])                          # [K, ...]
            next_states = pred.next_states.unsqueeze(0)
            r, c = pred.rewards.reshape(1, n_samples), pred.costs.reshape(1, n_samples)
        else:
            pred = model.predict(states, a)                                # [E, K, ...]
            next_states, r, c = pred.next_states, pred.rewards, pred.costs
        if next_states.shape != (n_members, n_samples, model.state_dim) or \
                r.shape != (n_members, n_samples) or c.shape != (n_members, n_samples):
            raise ValueError(
                f"model.predict: returned shapes {tuple(pred.next_states.shape)}, "
                f"{tuple(pred.rewards.shape)}, {tuple(pred.costs.shape)}; expected "
                f"[N, S], [N], [N] (or with a leading member dimension E={n_members})")
        rewards[:, :, j] = r
        costs[:, :, j] = c
        states = next_states
        if path is not None:
            path.append(states)
    kept = torch.stack(path, dim=2) if path is not None else None         # [E, K, H+1, S]
    return Rollout(rewards, costs, kept, states)
