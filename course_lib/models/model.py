"""`DynamicsModel`: the learned model of the thesis behind one batched predict call.

It owns the network (one `DynamicsNet`, or an `EnsembleNet` of E members), the
standardisation of inputs and targets, and the delta-state choice of eq. 5, so planners
pass raw states and actions and get raw next states, rewards and costs back. It implements
`course_lib.protocols.BatchedModel`.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from course_lib.validation import check_positive
from course_lib.models.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from course_lib.models.ensemble import EnsembleNet
from course_lib.models.network import DynamicsNet, ModelConfig, SplitNet, resolve_device
from course_lib.models.scaler import Standardizer
from course_lib.protocols import Prediction


class DynamicsModel(nn.Module):
    """s_{t+1}, r_t, c_t from (s_t, a_t) with s_{t+1} = s_t + f_theta(s_t, a_t) (eq. 5).

    The network's outputs are the standardised change of state, reward and cost
    (``S + 2`` columns). With ``config.cost_head == "classifier"`` the cost column is a
    logit of P(cost > 0) and `predict` returns that probability, i.e. the expected cost of
    a 0/1 cost. ``n_members`` is ``config.ensemble_size`` (1 = the thesis's single net).

    ``config.separate_reward`` / ``separate_cost`` give those columns networks of their own
    (`SplitNet`; the output layout is unchanged). With ``config.cost_input == "next_state"``
    a further network ``cost_net`` computes the cost from the next state (the predicted one
    in `predict`), with ``"state_features"`` from chosen entries of the current state and
    the action; the main network's own cost column is then trained but not used.
    """

    def __init__(self, state_dim: int, action_dim: int, config: ModelConfig | None = None,
                 device=None):
        super().__init__()
        check_positive("state_dim", state_dim, integer=True)
        check_positive("action_dim", action_dim, integer=True)
        self.config = config if config is not None else ModelConfig()
        if not isinstance(self.config, ModelConfig):
            raise ValueError(f"config: got {type(config).__name__}, expected a ModelConfig")
        self.state_dim, self.action_dim = int(state_dim), int(action_dim)
        self.n_members = self.config.ensemble_size
        in_dim, out_dim = self.state_dim + self.action_dim, self.state_dim + 2
        c = self.config
        def build(out: int) -> nn.Module:
            if self.n_members == 1:
                return DynamicsNet(in_dim, out, c.hidden_sizes, c.activation)
            return EnsembleNet(self.n_members, in_dim, out, c.hidden_sizes, c.activation)

        if c.separate_reward or c.separate_cost:  # reward and/or cost from their own nets
            own = int(c.separate_reward) + int(c.separate_cost)
            self.net = SplitNet(build(out_dim - own), build(1) if c.separate_reward else None,
                                build(1) if c.separate_cost else None)
        else:
            self.net = build(out_dim)
        # cost_input="next_state": c_t = g(s_{t+1}); "state_features": c_t = h(s_t[f], a_t);
        # either from a network of its own
        self.cost_net = None
        if c.cost_input in ("next_state", "state_features"):
            feats = c.cost_features if c.cost_features is not None else range(self.state_dim)
            idx = torch.as_tensor(list(feats), dtype=torch.long)
            if int(idx.max()) >= self.state_dim:
                raise ValueError(f"cost_features: got index {int(idx.max())}, expected indices "
                                 f"below state_dim = {self.state_dim}")
            self.register_buffer("cost_idx", idx)
            width = len(idx) + (self.action_dim if c.cost_input == "state_features" else 0)
            self.cost_net = (DynamicsNet(width, 1, c.hidden_sizes, c.activation)
                             if self.n_members == 1 else
                             EnsembleNet(self.n_members, width, 1, c.hidden_sizes,
                                         c.activation))
        self.input_scaler = Standardizer(in_dim)
        self.target_scaler = Standardizer(out_dim)
        # a `ValueFunction` fitted after the model on the MPC episodes (None until then);
        # saved with the model, read by a planner as its terminal value
        self.value = None
        self.n_fits = 0  # how many times `fit` ran (part of each fit's batch-order seed)
        self.reset_parameters()
        target = resolve_device(self.config.device if device is None else device)
        if target.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"device: got {str(target)!r} but CUDA is not available here; "
                             "expected 'auto' or 'cpu'")
        self.to(target)

    # ------------------------------------------------------------------ basics
    @property
    def device(self) -> torch.device:
        """Where the weights live; `predict` expects its tensors there."""
        return self.input_scaler.mean.device

    @property
    def classifier(self) -> bool:
        """True when the cost head is a classifier (predicts P(cost > 0))."""
        return self.config.cost_head == "classifier"

    def reset_parameters(self) -> None:
        """Fresh weights from ``config.init`` and ``config.seed`` (same seed, same weights)."""
        g = torch.Generator().manual_seed(self.config.seed)
        device = self.input_scaler.mean.device
        for net in (self.net, self.cost_net):
            if net is not None:
                net.to("cpu")
                net.reset_parameters(self.config.init, g, self.config.init_std)
                net.to(device)

    def __repr__(self) -> str:
        c = self.config
        return (f"DynamicsModel(state_dim={self.state_dim}, action_dim={self.action_dim}, "
                f"hidden={list(c.hidden_sizes)}, activation={c.activation!r}, "
                f"members={self.n_members}, cost_head={c.cost_head!r}, device={self.device})")

    # ------------------------------------------------------------------ predict
    def _check_batch(self, states: torch.Tensor, actions: torch.Tensor):
        if not isinstance(states, torch.Tensor) or not isinstance(actions, torch.Tensor):
            raise ValueError(f"states, actions: got {type(states).__name__}, "
                             f"{type(actions).__name__}; expected torch tensors "
                             "(use predict_numpy for numpy arrays)")
        if states.dtype != torch.float32 or actions.dtype != torch.float32:
            raise ValueError(f"states, actions: got dtypes {states.dtype}, {actions.dtype}; "
                             "expected torch.float32")
        if states.shape[-1] != self.state_dim or states.dim() not in (2, 3):
            raise ValueError(f"states: got shape {tuple(states.shape)}, expected "
                             f"[N, {self.state_dim}] or [E, N, {self.state_dim}]")
        if actions.shape[-1] != self.action_dim or actions.dim() not in (2, 3):
            raise ValueError(f"actions: got shape {tuple(actions.shape)}, expected "
                             f"[N, {self.action_dim}] or [E, N, {self.action_dim}]")
        if states.dim() != actions.dim():  # one side shared by every member
            if states.dim() == 2:
                states = states.expand(actions.shape[0], -1, -1)
            else:
                actions = actions.expand(states.shape[0], -1, -1)
        if states.dim() == 3 and self.n_members > 1 and states.shape[0] != self.n_members:
            raise ValueError(f"states: got {states.shape[0]} member batches "
                             f"{tuple(states.shape)}, expected {self.n_members} (one per member)")
        if states.shape[:-1] != actions.shape[:-1]:
            raise ValueError(f"states, actions: batch shapes {tuple(states.shape[:-1])} and "
                             f"{tuple(actions.shape[:-1])} differ")
        return states, actions

    def cost_net_inputs(self, states: torch.Tensor, actions: torch.Tensor,
                        next_states: torch.Tensor) -> torch.Tensor:
        """What ``cost_net`` reads, standardised: the chosen entries of the next state
        (``cost_input="next_state"``) or of the current state followed by the action
        (``"state_features"``)."""
        if self.config.cost_input == "next_state":  # raised by a planning copy's margin
            return self.cost_inputs(next_states, self.cost_margin)
        idx, s = self.cost_idx, self.state_dim
        mean, std = self.input_scaler.mean, self.input_scaler.std
        return torch.cat([(states[..., idx] - mean[idx]) / std[idx],
                          (actions - mean[s:]) / std[s:]], dim=-1)

    def cost_inputs(self, next_states: torch.Tensor, margin: float = 0.0) -> torch.Tensor:
        """Raw next states -> the standardised entries the next-state cost net reads,
        each raised by ``margin`` first (see `with_cost_margin`)."""
        idx = self.cost_idx
        mean, std = self.input_scaler.mean[idx], self.input_scaler.std[idx]
        if self.config.cost_rotations:  # one scale for every bin, so a rotation is exact
            mean, std = mean.mean(), std.mean()
        return (next_states[..., idx] + margin - mean) / std

    def forward_standardized(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Raw (s, a) -> the network's standardised outputs (with autograd; used by fit)."""
        x = self.input_scaler.transform(torch.cat([states, actions], dim=-1))
        return self.net(x)

    @torch.no_grad()
    def predict(self, states: torch.Tensor, actions: torch.Tensor) -> Prediction:
        """Batched prediction on raw float32 tensors on ``self.device`` (BatchedModel).

        states ``[N, S]`` or ``[E, N, S]``, actions ``[N, A]`` or ``[E, N, A]``. A single
        model returns ``[N, S]``, ``[N]``, ``[N]``; an ensemble ``[E, N, S]``, ``[E, N]``,
        ``[E, N]`` (a ``[N, ...]`` input is shared by all members). No NaN check here:
        this is the planner's hot path.
        """
        states, actions = self._check_batch(states, actions)
        out = self.target_scaler.inverse(self.forward_standardized(states, actions))
        s = self.state_dim
        next_states = states + out[..., :s]  # eq. 5: s_{t+1} = s_t + f_theta(s_t, a_t)
        costs = out[..., s + 1]
        if self.cost_net is not None:  # g(s_{t+1}) on the predicted next state, or h(s_t, a_t)
            z = self.cost_net(self.cost_net_inputs(states, actions, next_states))[..., 0]
            costs = z if self.classifier else z * self.target_scaler.inverse_scale[-1] + \
                self.target_scaler.mean[-1]
        if self.classifier:
            costs = torch.sigmoid(costs)
        return Prediction(next_states, out[..., s], costs)

    cost_margin = 0.0  # set only on a planning copy, by `with_cost_margin`

    def with_cost_margin(self, margin: float) -> DynamicsModel:
        """A planning copy of this model (the same weights and scalers) whose next-state
        cost net g sees every entry it reads raised by ``margin`` (raw units) before it
        judges the predicted state. For a proximity reading such as ``hazards_nearest``
        (1 - distance / range) this inflates every hazard by ``margin`` x the lidar range:
        a plan the model predicts to pass just outside is counted as entering, which buys
        a margin for the model's error. Fitting is unaffected; only a copy carries it."""
        if self.config.cost_input != "next_state" or self.cost_net is None:
            raise ValueError(f"cost_margin: got {margin!r}, but it needs a next-state cost "
                             f"net (cost_input='next_state'); the model has cost_input="
                             f"{self.config.cost_input!r}")
        if isinstance(margin, bool) or not isinstance(margin, (int, float)) or margin < 0:
            raise ValueError(f"cost_margin: got {margin!r}, expected a number >= 0")
        clone = copy.copy(self)  # shares parameters and buffers; only the margin differs
        clone.__dict__["cost_margin"] = float(margin)
        return clone

    def predict_numpy(self, states, actions):
        """Numpy in, numpy out (float32), for lessons: [S] or [N, S] states, [A] or [N, A]."""
        s = np.array(states, dtype=np.float32)  # a copy: torch wants writable memory
        a = np.array(actions, dtype=np.float32)
        single = s.ndim == 1
        s, a = np.atleast_2d(s), np.atleast_2d(a)
        for name, arr in (("states", s), ("actions", a)):
            if not np.isfinite(arr).all():
                raise ValueError(f"{name}: contains NaN or inf; expected finite numbers")
        pred = self.predict(torch.from_numpy(s).to(self.device), torch.from_numpy(a).to(self.device))
        out = tuple(t.cpu().numpy() for t in pred)
        if single:  # drop the batch axis again
            next_states, rewards, costs = out
            out = (next_states[..., 0, :], rewards[..., 0], costs[..., 0])
        return out

    @torch.no_grad()
    def uncertainty(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Ensemble disagreement per sample, ``[N]``: the std across members of the
        standardised predicted change of state, averaged over state entries (0 for E = 1)."""
        states, actions = self._check_batch(states, actions)
        z = self.forward_standardized(states, actions)[..., : self.state_dim]
        if self.n_members == 1:
            return torch.zeros(z.shape[:-1], device=z.device)
        return z.std(dim=0, unbiased=False).mean(dim=-1)

    def member(self, e: int) -> DynamicsModel:
        """Ensemble member e as a stand-alone single model (same scalers, copied weights)."""
        if self.n_members == 1:
            if e != 0:
                raise ValueError(f"e: got {e!r}, expected 0 for a single model")
            return self
        single = DynamicsModel(self.state_dim, self.action_dim,
                               self.config.replace(ensemble_size=1), device=self.device)
        single.net = self.net.member(e)
        if self.cost_net is not None:
            single.cost_net = self.cost_net.member(e)
        single.input_scaler.load_state_dict(self.input_scaler.state_dict())
        single.target_scaler.load_state_dict(self.target_scaler.state_dict())
        return single

    # ------------------------------------------------------------------ fit
    def fit(self, data, epochs: int | None = None, warm_start: bool = True,
            progress: bool = True, seed: int | None = None):
        """Train on a `ReplayBuffer` or `Transitions` and return a `LearningCurve`.

        See `course_lib.models.training.fit`: 80/20 split, standardisation refitted on the
        training split, mini-batches of ``config.batch_size``, ``epochs`` (default
        ``config.epochs``); ``warm_start=False`` re-initialises the weights first.
        """
        from course_lib.models.training import fit

        return fit(self, data, epochs=epochs, warm_start=warm_start, progress=progress, seed=seed)

    # ------------------------------------------------------------------ files
    def save(self, path) -> None:
        """Weights, scaler statistics and config in one file, written atomically."""
        state = {k: v.detach().cpu() for k, v in self.state_dict().items()}
        value = self.value.settings() if self.value is not None else None
        save_checkpoint(path, {"config": self.config.to_dict(), "state_dim": self.state_dim,
                               "action_dim": self.action_dim, "n_fits": self.n_fits,
                               "state_dict": state, "value": value})

    @classmethod
    def load(cls, path, device="auto") -> DynamicsModel:
        """Rebuild a saved model; predicts bit-for-bit as the saved one did on the same device.

        ``device`` defaults to ``auto`` (CUDA when present), so a model trained on a GPU
        loads on a laptop; pass ``None`` to use the device named in the saved config.
        """
        payload = load_checkpoint(path)
        try:
            config = ModelConfig.from_dict(payload["config"])
            model = cls(payload["state_dim"], payload["action_dim"], config, device="cpu")
            if payload.get("value"):  # the value past the horizon, when one was fitted
                from course_lib.models.value import ValueFunction

                model.value = ValueFunction(**payload["value"])
            model.load_state_dict(payload["state_dict"])
        except (KeyError, ValueError, RuntimeError, TypeError) as err:
            raise CheckpointError(f"checkpoint {str(path)!r} does not match a DynamicsModel "
                                  f"({type(err).__name__}: {err})") from err
        model.n_fits = int(payload.get("n_fits", 0))
        return model.to(resolve_device(config.device if device is None else device))
