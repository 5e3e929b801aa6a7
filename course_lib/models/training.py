"""Training the dynamics model and measuring it (thesis 2.5, 3.3 and the curves of 3.5).

`fit` is supervised learning as section 3.3 runs it: split the data 80/20, standardise with
statistics of the training part, minimise the loss over mini-batches for a number of
epochs, and record train and test loss after every epoch (Figures 23-26).
`multi_step_error` shows how one-step errors compound over an open-loop horizon (the
"inaccurate model" problem of section 2.1).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from course_lib.models.data import ReplayBuffer, Transitions, split_by_episode, split_indices
from course_lib.validation import check_int

EVAL_CHUNK = 8192


@dataclass
class LearningCurve:
    """Per-epoch losses of one `fit` (standardised units, the quantity minimised) and test
    RMSE in raw units; ``baseline_rmse_state`` is the "no change" predictor s' = s on the
    test split. Cost precision / recall use the threshold 0.5 (0.0 when undefined)."""

    epochs: list[int] = field(default_factory=list)
    train_loss: list[float] = field(default_factory=list)
    train_state: list[float] = field(default_factory=list)
    train_reward: list[float] = field(default_factory=list)
    train_cost: list[float] = field(default_factory=list)
    test_loss: list[float] = field(default_factory=list)
    test_state: list[float] = field(default_factory=list)
    test_reward: list[float] = field(default_factory=list)
    test_cost: list[float] = field(default_factory=list)
    test_rmse_state: list[float] = field(default_factory=list)
    test_rmse_reward: list[float] = field(default_factory=list)
    test_rmse_cost: list[float] = field(default_factory=list)
    cost_precision: list[float] = field(default_factory=list)
    cost_recall: list[float] = field(default_factory=list)
    baseline_rmse_state: float = float("nan")
    n_train: int = 0
    n_test: int = 0
    n_unsafe_test: int = 0
    train_s: float = 0.0
    eval_s: float = 0.0

    @property
    def samples_per_s(self) -> float:
        """Training throughput (samples through forward + backward + step per second)."""
        return self.n_train * len(self.epochs) / self.train_s if self.train_s > 0 else 0.0

    def to_dict(self) -> dict:
        """JSON-ready dict (lists of floats), e.g. for a run folder's curves file."""
        return {**dataclasses.asdict(self), "samples_per_s": self.samples_per_s}

    def last(self) -> dict:
        """The final epoch's numbers, one value per key."""
        return {k: v[-1] for k, v in dataclasses.asdict(self).items()
                if isinstance(v, list) and v}


def as_transitions(data) -> Transitions:
    """A `ReplayBuffer`, `Transitions`, dict or tuple (s, a, s', r, c) -> `Transitions`."""
    if isinstance(data, ReplayBuffer):
        return data.arrays()
    if isinstance(data, Transitions):
        return data
    if isinstance(data, dict):
        data = tuple(data[k] for k in ("states", "actions", "next_states", "rewards", "costs"))
    if isinstance(data, (tuple, list)) and len(data) >= 5:
        s, a, s1, r, c = (np.asarray(x, dtype=np.float32) for x in data[:5])
        n = len(r)
        return Transitions(s, a, s1, r.reshape(-1), c.reshape(-1), np.zeros(n, bool),
                           np.zeros(n, np.int64), np.zeros(n, np.int64))
    raise ValueError(f"data: got {type(data).__name__}, expected a ReplayBuffer, Transitions, "
                     "a dict or a tuple (states, actions, next_states, rewards, costs)")


def check_data(model, t: Transitions) -> None:
    n = len(t.rewards)
    shapes = {"states": (n, model.state_dim), "actions": (n, model.action_dim),
              "next_states": (n, model.state_dim), "costs": (n,)}
    for name, shape in shapes.items():
        arr = getattr(t, name)
        if arr.shape != shape:
            raise ValueError(f"{name}: got shape {arr.shape}, expected {shape}")
    for name in ("states", "actions", "next_states", "rewards", "costs"):
        if not np.isfinite(getattr(t, name)).all():
            raise ValueError(f"{name}: contains NaN or inf; expected finite numbers")


def elementwise_loss(model, pred: torch.Tensor, target: torch.Tensor, pos_weight) -> torch.Tensor:
    """Loss per sample and output column (eqs. 16, 17, 19; BCE for a classifier cost)."""
    c = model.config
    if c.loss == "mse":
        elem = (pred - target).square()
    elif c.loss == "mae":
        elem = (pred - target).abs()
    else:
        elem = F.huber_loss(pred, target, reduction="none", delta=c.huber_delta)
    if model.classifier:
        bce = F.binary_cross_entropy_with_logits(pred[..., -1], target[..., -1],
                                                 pos_weight=pos_weight, reduction="none")
        elem = torch.cat([elem[..., :-1], bce.unsqueeze(-1)], dim=-1)
    return elem


def make_optimizer(model, net=None):
    c, params = model.config, (model.net if net is None else net).parameters()
    if c.optimizer == "adam":
        return torch.optim.Adam(params, lr=c.lr, weight_decay=c.weight_decay)
    if c.optimizer == "sgd":
        return torch.optim.SGD(params, lr=c.lr, momentum=c.momentum, weight_decay=c.weight_decay)
    return torch.optim.RMSprop(params, lr=c.lr, weight_decay=c.weight_decay)


def parts(col_loss: np.ndarray, s: int) -> tuple[float, float, float, float]:
    """Per-column mean loss -> (total, state, reward, cost)."""
    return (float(col_loss.mean()), float(col_loss[:s].mean()), float(col_loss[s]),
            float(col_loss[s + 1]))


def fit(model, data, epochs: int | None = None, warm_start: bool = True, progress: bool = True,
        seed: int | None = None) -> LearningCurve:
    """Train ``model`` (a `DynamicsModel`) on ``data`` and return its `LearningCurve`.

    Inputs are (s, a), targets (s' - s, r, c) (eq. 5, `DynamicsModel.training_pairs`),
    both standardised with statistics of the training split. Each epoch visits the
    training rows in a fresh random order, in contiguous mini-batches sliced from one
    permuted tensor. Ensemble members each see their own bootstrap resample (their [E, B]
    rows gathered per batch). Same seed, same data -> same weights, split and curve.
    """
    cfg = model.config
    epochs = check_int("epochs", cfg.epochs if epochs is None else epochs, 1)
    t = as_transitions(data)
    check_data(model, t)
    seed = cfg.seed if seed is None else seed
    train_idx, test_idx = split(t, cfg.test_split, cfg.test_fraction, seed)
    x, y = model.training_pairs(t.states, t.actions, t.next_states, t.rewards, t.costs)
    fit_scalers(model, x[train_idx], y[train_idx], warm_start)
    x_train, y_train = standardized(model, x[train_idx], y[train_idx])
    x_test, y_test = standardized(model, x[test_idx], y[test_idx])
    unsafe_test = torch.from_numpy(t.costs[test_idx] > 0).to(model.device)
    pos_weight = cost_pos_weight(model, t.costs[train_idx])
    gen, boot = fit_generator(model, seed, len(train_idx))
    optimizer = make_optimizer(model)
    curve = start_curve(t, train_idx, test_idx, unsafe_test)
    loss_fn = functools.partial(elementwise_loss, model, pos_weight=pos_weight)

    def train_step():
        return train_epoch(model.net, optimizer, x_train, y_train, cfg.batch_size, gen,
                           loss_fn, boot=boot).cpu().numpy()

    return run_epochs(model, curve, epochs, train_step,
                      lambda: evaluate(model, x_test, y_test, unsafe_test, pos_weight),
                      progress)


def run_epochs(model, curve: LearningCurve, epochs: int, train_step, test_step,
               progress: bool) -> LearningCurve:
    """``epochs`` rounds of ``train_step()`` (the per-column training loss ``[S + 2]``)
    and ``test_step()`` (the held-out numbers of `evaluate`), timed and recorded in
    ``curve``; the networks are left in eval mode."""
    from tqdm.auto import tqdm

    bar = tqdm(range(epochs), desc="fit", disable=not progress, leave=False)
    for epoch in bar:
        start = time.perf_counter()
        train_cols = train_step()
        mid = time.perf_counter()
        test = test_step()
        curve.train_s += mid - start
        curve.eval_s += time.perf_counter() - mid
        record(curve, epoch + 1, parts(train_cols, model.state_dim), test)
        bar.set_postfix(train=f"{curve.train_loss[-1]:.4f}", test=f"{curve.test_loss[-1]:.4f}")
    bar.close()
    for net in model.nets():
        net.eval()
    return curve


def split(t: Transitions, how: str, test_fraction: float, seed: int):
    """Training and test rows: a random share of the rows (the thesis) or of the episodes."""
    if how == "episodes":
        return split_by_episode(t.episodes, test_fraction, seed)
    return split_indices(len(t.rewards), test_fraction, seed)


def fit_scalers(model, x_train: np.ndarray, y_train: np.ndarray, warm_start: bool) -> None:
    """Standardisation refitted on the training split (a classifier's label stays 0/1);
    without ``warm_start`` the weights start afresh too."""
    model.input_scaler.fit(x_train)
    model.target_scaler.fit(y_train)
    if model.classifier:  # the cost column stays a 0/1 label for the cross-entropy
        model.target_scaler.set_identity(-1)
    if not warm_start:
        model.reset_parameters()


def standardized(model, x: np.ndarray, y: np.ndarray):
    """Raw inputs and targets -> standardised tensors on the model's device."""
    device = model.device
    return (model.input_scaler.transform(torch.from_numpy(x).to(device)),
            model.target_scaler.transform(torch.from_numpy(y).to(device)))


def cost_pos_weight(model, train_costs: np.ndarray):
    """The classifier's weight of an unsafe row: ``cost_pos_weight``, or n_safe / n_unsafe
    of the training rows (None for a regression cost)."""
    if not model.classifier:
        return None
    n_pos = float((train_costs > 0).sum())
    n = len(train_costs)
    w = model.config.cost_pos_weight or (max(n - n_pos, 1.0) / max(n_pos, 1.0))
    return torch.tensor(w, device=model.device)


def fit_generator(model, seed: int, n: int):
    """The fit's random stream (seeded by the seed and how many fits came before) and,
    for an ensemble, each member's bootstrap rows ``[E, n]``."""
    gen = torch.Generator().manual_seed(seed * 1_000_003 + model.n_fits)
    model.n_fits += 1
    boot = None
    if model.n_members > 1:
        boot = (torch.randint(n, (model.n_members, n), generator=gen) if model.config.bootstrap
                else torch.arange(n).expand(model.n_members, n))
    return gen, boot


def start_curve(t: Transitions, train_idx, test_idx, unsafe_test) -> LearningCurve:
    curve = LearningCurve(n_train=len(train_idx), n_test=len(test_idx),
                          n_unsafe_test=int(unsafe_test.sum()))
    curve.baseline_rmse_state = float(np.sqrt(np.mean(
        (t.next_states[test_idx] - t.states[test_idx]).astype(np.float64) ** 2)))
    return curve


def train_epoch(net, optimizer, x: torch.Tensor, y: torch.Tensor, batch_size: int,
                generator: torch.Generator, elementwise_loss=None, boot=None) -> torch.Tensor:
    """One epoch of mini-batch training (thesis 2.5): a fresh random order of the rows,
    contiguous mini-batches sliced from one permuted tensor, and for each batch
    zero_grad / backward / step. Returns the mean loss per target column ``[D]``.

    ``elementwise_loss(pred, target)`` defaults to the squared error. For an ensemble,
    ``boot`` ``[E, n]`` holds each member's bootstrap rows; each member visits them in its
    own order and the loss is the sum of the members' mean losses.
    """
    if elementwise_loss is None:
        elementwise_loss = lambda pred, target: (pred - target).square()  # noqa: E731
    n, device = x.shape[0], x.device
    net.train()
    if boot is None:  # one gather per epoch, then contiguous slices (views)
        perm = torch.randperm(n, generator=generator).to(device)
        xp, yp = x[perm], y[perm]
    else:  # [E, B] rows per batch: an E-fold copy of the data is never made
        order = torch.argsort(torch.rand(boot.shape[0], n, generator=generator), dim=1)
        perm = boot.gather(1, order).to(device)
    col_sum = torch.zeros(y.shape[1], device=device, dtype=torch.float64)
    for b in range(0, n, batch_size):
        if boot is None:
            xb, yb = xp[b:b + batch_size], yp[b:b + batch_size]
        else:
            rows = perm[:, b:b + batch_size]
            xb, yb = x[rows], y[rows]
        elem = elementwise_loss(net(xb), yb)
        loss = elem.mean() if boot is None else elem.mean(dim=(1, 2)).sum()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        col_sum += elem.detach().reshape(-1, elem.shape[-1]).sum(0)
    return col_sum / (n * (1 if boot is None else boot.shape[0]))


def record(curve: LearningCurve, epoch: int, train: tuple, test: dict) -> None:
    curve.epochs.append(epoch)
    for name, value in zip(("loss", "state", "reward", "cost"), train, strict=True):
        getattr(curve, f"train_{name}").append(value)
    for name, value in test.items():
        getattr(curve, name).append(value)


@torch.no_grad()
def evaluate(model, x_z: torch.Tensor, y_z: torch.Tensor, unsafe: torch.Tensor,
             pos_weight=None, outputs=None) -> dict:
    """Test losses (standardised), RMSE in raw units and cost precision / recall.

    ``x_z``, ``y_z`` are standardised inputs and targets; for an ensemble the loss is the
    members' mean and the RMSE is that of the members' mean prediction. ``outputs(i, j)``
    gives the standardised outputs of test rows i..j (default: ``model.net``'s).
    """
    for net in model.nets():
        net.eval()
    s = model.state_dim
    col_loss = torch.zeros(y_z.shape[1], dtype=torch.float64, device=y_z.device)
    sq_err = torch.zeros(y_z.shape[1], dtype=torch.float64, device=y_z.device)
    predicted_unsafe = []
    for i in range(0, len(x_z), EVAL_CHUNK):
        xb, yb = x_z[i:i + EVAL_CHUNK], y_z[i:i + EVAL_CHUNK]
        out = model.net(xb) if outputs is None else outputs(i, i + EVAL_CHUNK)
        elem = elementwise_loss(model, out, yb.expand_as(out), pos_weight)
        col_loss += elem.reshape(-1, elem.shape[-1]).sum(0) / model.n_members
        mean_out = out.mean(0) if model.n_members > 1 else out
        raw_err = (mean_out - yb) * model.target_scaler.inverse_scale
        cost = model.target_scaler.inverse(mean_out)[:, -1]
        if model.classifier:
            prob = torch.sigmoid(out[..., -1])
            cost = prob.mean(0) if model.n_members > 1 else prob
            raw_err[:, -1] = cost - yb[:, -1]
        sq_err += raw_err.double().square().sum(0)
        predicted_unsafe.append(cost >= 0.5)
    n = max(len(x_z), 1)
    total, state, reward, cost_loss = parts((col_loss / n).cpu().numpy(), s)
    rmse = (sq_err / n).cpu().numpy()
    pred = torch.cat(predicted_unsafe) if predicted_unsafe else unsafe
    tp = int((pred & unsafe).sum())
    precision = tp / int(pred.sum()) if int(pred.sum()) else 0.0
    recall = tp / int(unsafe.sum()) if int(unsafe.sum()) else 0.0
    return {"test_loss": total, "test_state": state, "test_reward": reward,
            "test_cost": cost_loss, "test_rmse_state": math.sqrt(rmse[:s].mean()),
            "test_rmse_reward": math.sqrt(rmse[s]), "test_rmse_cost": math.sqrt(rmse[s + 1]),
            "cost_precision": precision, "cost_recall": recall}


@torch.no_grad()
def multi_step_error(model, data, horizon: int = 10, n_starts: int = 256, seed: int = 0,
                     per_dim: bool = False) -> np.ndarray:
    """Open-loop prediction error over ``horizon`` steps along real trajectories (2.1).

    From ``n_starts`` random states s_t of the data, the model is rolled forward with the
    actions that were really taken, feeding its own predictions back in, and compared with
    the real s_{t+k}. Returns the RMSE in raw units for k = 1..H, ``[H]`` (``[H, S]`` with
    ``per_dim``). Only windows inside one episode are used (needs episode ids, so pass a
    `ReplayBuffer` or `Transitions`). Ensemble members each roll out their own trajectory.
    """
    check_int("horizon", horizon, 1)
    check_int("n_starts", n_starts, 1)
    t = as_transitions(data)
    check_data(model, t)
    T = len(t.rewards)
    if T < horizon:
        raise ValueError(f"horizon: got {horizon}, longer than the data ({T} transitions)")
    last = np.arange(T - horizon + 1) + horizon - 1
    valid = np.flatnonzero(t.episodes[: T - horizon + 1] == t.episodes[last])
    if len(valid) == 0:
        raise ValueError(f"horizon: got {horizon}, but no episode in the data is that long")
    rng = np.random.default_rng(seed)
    starts = rng.choice(valid, size=min(n_starts, len(valid)), replace=False)
    follow = (starts[:, None] + np.arange(horizon - 1)).reshape(-1)
    if not np.allclose(t.next_states[follow], t.states[follow + 1], atol=1e-5):
        raise ValueError("data: rows of one episode are not consecutive steps (s'_t != s_{t+1}); "
                         "multi_step_error needs whole trajectories as a ReplayBuffer stores them")
    dev = model.device
    state = torch.from_numpy(t.states[starts]).to(dev)
    errors = np.zeros((horizon, model.state_dim))
    for k in range(horizon):
        action = torch.from_numpy(t.actions[starts + k]).to(dev)
        state = model.predict(state, action).next_states
        truth = torch.from_numpy(t.next_states[starts + k]).to(dev)
        sq = (state - truth).double().square()
        errors[k] = sq.reshape(-1, model.state_dim).mean(0).cpu().numpy()
    return np.sqrt(errors) if per_dim else np.sqrt(errors.mean(1))
