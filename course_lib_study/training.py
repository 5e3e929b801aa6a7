"""Training the study's model: the core fit (`course_lib.models.training`) with a cost
net of its own, near-miss cost labels, repeated on-policy rows and lidar rotations.

The steps are those of the core fit in the same order, so a `StudyModel` with none of
the levers set trains exactly as a `DynamicsModel` does; the cost net's epoch follows the
main network's in every epoch.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from course_lib.models import Transitions
from course_lib.models.training import (
    LearningCurve,
    as_transitions,
    check_data,
    cost_pos_weight,
    elementwise_loss,
    fit_generator,
    fit_scalers,
    make_optimizer,
    run_epochs,
    split,
    standardized,
    start_curve,
    train_epoch,
)
from course_lib.models.training import evaluate as core_evaluate
from course_lib.validation import check_int


def near_miss_costs(costs: np.ndarray, episodes: np.ndarray, lookahead: int) -> np.ndarray:
    """Cost targets widened in time: row t gets max(c_t, ..., c_{t+n}) over the rows of its
    own episode (rows are consecutive steps, oldest first, as a `ReplayBuffer` stores them).

    With ``lookahead = 0`` the costs come back unchanged. ``costs`` and ``episodes`` are
    ``[T]``; returns float32 ``[T]``.
    """
    costs = np.asarray(costs, dtype=np.float32)
    out = costs.copy()
    episodes = np.asarray(episodes)
    for k in range(1, int(lookahead) + 1):
        same = episodes[k:] == episodes[:-k]       # t and t+k belong to one episode
        np.maximum(out[:-k], np.where(same, costs[k:], 0.0), out=out[:-k])
    return out


def onpolicy_rows(train_idx: np.ndarray, iterations: np.ndarray, repeat: int) -> np.ndarray:
    """The training rows with every MPC row (iteration >= 2) listed ``repeat`` times."""
    if repeat <= 1:
        return train_idx
    mpc = train_idx[np.asarray(iterations)[train_idx] >= 2]
    return np.concatenate([train_idx, np.repeat(mpc, repeat - 1)])


def rotated(x: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Each row's entries rolled by its own random number of positions (a circular lidar
    turned around the robot); ``x`` is ``[N, F]``."""
    n, width = x.shape
    shift = torch.randint(width, (n, 1), generator=generator).to(x.device)
    cols = (torch.arange(width, device=x.device).unsqueeze(0) + shift) % width
    return x.gather(1, cols)


def fit(model, data, epochs: int | None = None, warm_start: bool = True, progress: bool = True,
        seed: int | None = None) -> LearningCurve:
    """Train ``model`` (a `StudyModel`) on ``data`` and return its `LearningCurve`.

    Inputs are (s, a), targets (s' - s, r, c) (eq. 5), both standardised with scikit-learn
    statistics of the training split. Each epoch visits the training rows in a fresh
    random order, in contiguous mini-batches sliced from one permuted tensor. Ensemble
    members each see their own bootstrap resample (their [E, B] rows gathered per batch).
    ``config.cost_lookahead`` turns the cost target into the near-miss label of
    `near_miss_costs` (test precision / recall are then measured against it too);
    ``config.onpolicy_repeat`` repeats the MPC rows of the training split (`onpolicy_rows`).
    Same seed, same data -> same weights, split and curve.
    """
    cfg = model.config
    epochs = check_int("epochs", cfg.epochs if epochs is None else epochs, 1)
    t = as_transitions(data)
    check_data(model, t)
    seed = cfg.seed if seed is None else seed
    train_idx, test_idx = split(t, cfg.test_split, cfg.test_fraction, seed)
    costs = near_miss_costs(t.costs, t.episodes, cfg.cost_lookahead)  # = t.costs for n = 0
    x, y = model.training_pairs(t.states, t.actions, t.next_states, t.rewards, costs)
    fit_scalers(model, x[train_idx], y[train_idx], warm_start)
    train_idx = onpolicy_rows(train_idx, t.iterations, cfg.onpolicy_repeat)
    x_train, y_train = standardized(model, x[train_idx], y[train_idx])
    x_test, y_test = standardized(model, x[test_idx], y[test_idx])
    xc_train, xc_test = cost_net_inputs(model, t, train_idx), cost_net_inputs(model, t, test_idx)
    unsafe_test = torch.from_numpy(costs[test_idx] > 0).to(model.device)
    pos_weight = cost_pos_weight(model, costs[train_idx])
    gen, boot = fit_generator(model, seed, len(train_idx))
    optimizer = make_optimizer(model)
    cost_optimizer = None if model.cost_net is None else make_optimizer(model, model.cost_net)
    curve = start_curve(t, train_idx, test_idx, unsafe_test)
    loss_fn = functools.partial(elementwise_loss, model, pos_weight=pos_weight)

    def train_step():
        cols = train_epoch(model.net, optimizer, x_train, y_train, cfg.batch_size, gen,
                           loss_fn, boot=boot).cpu().numpy()
        if cost_optimizer is not None:  # the cost net learns the cost column on its own
            xc = rotated(xc_train, gen) if cfg.cost_rotations else xc_train
            cols[-1] = train_epoch(model.cost_net, cost_optimizer, xc, y_train[:, -1:],
                                   cfg.batch_size, gen, loss_fn, boot=boot).cpu().numpy()[-1]
        return cols

    return run_epochs(model, curve, epochs, train_step,
                      lambda: evaluate(model, x_test, y_test, unsafe_test, pos_weight, xc_test),
                      progress)


def cost_net_inputs(model, t: Transitions, idx: np.ndarray):
    """The cost net's standardised inputs for rows ``idx`` (None without a cost net)."""
    if model.cost_net is None:
        return None

    def part(a):
        return torch.from_numpy(np.asarray(a[idx], dtype=np.float32)).to(model.device)

    return model.cost_net_inputs(part(t.states), part(t.actions), part(t.next_states))


def evaluate(model, x_z: torch.Tensor, y_z: torch.Tensor, unsafe: torch.Tensor,
             pos_weight=None, xc_z: torch.Tensor | None = None) -> dict:
    """The core `evaluate` with the cost net's output in the cost column (``xc_z``: its
    standardised inputs)."""
    if model.cost_net is None:
        return core_evaluate(model, x_z, y_z, unsafe, pos_weight)

    def outputs(i: int, j: int) -> torch.Tensor:
        out = model.net(x_z[i:j])
        return torch.cat([out[..., :-1], model.cost_net(xc_z[i:j])], dim=-1)

    return core_evaluate(model, x_z, y_z, unsafe, pos_weight, outputs)
