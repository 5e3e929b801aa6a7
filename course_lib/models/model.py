"""`DynamicsModel`: the learned model of the thesis behind one batched predict call.

It owns the network (one `DynamicsNet`, or an `EnsembleNet` of E members), the
standardisation of inputs and targets, and the delta-state choice of eq. 5, so planners
pass raw states and actions and get raw next states, rewards and costs back. It implements
`course_lib.protocols.BatchedModel`.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from course_lib.models.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from course_lib.models.ensemble import EnsembleNet
from course_lib.models.network import DynamicsNet, ModelConfig, resolve_device
from course_lib.models.scaler import Standardizer
from course_lib.protocols import Prediction
from course_lib.validation import check_int


class DynamicsModel(nn.Module):
    """s_{t+1}, r_t, c_t from (s_t, a_t) with s_{t+1} = s_t + f_theta(s_t, a_t) (eq. 5).

    The network's outputs are the standardised change of state, reward and cost
    (``S + 2`` columns). With ``config.cost_head == "classifier"`` the cost column is a
    logit of P(cost > 0) and `predict` returns that probability, i.e. the expected cost of
    a 0/1 cost. ``n_members`` is ``config.ensemble_size`` (1 = the thesis's single net).

    Eq. 5 reads in two places of this class: `training_pairs` builds the targets
    s_{t+1} - s_t, and `predict` adds the predicted change back to s_t.
    """

    config_class = ModelConfig  # what `load` rebuilds the saved config as

    def __init__(self, state_dim: int, action_dim: int, config: ModelConfig | None = None,
                 device=None):
        super().__init__()
        check_int("state_dim", state_dim, 1)
        check_int("action_dim", action_dim, 1)
        self.config = config if config is not None else self.config_class()
        if not isinstance(self.config, self.config_class):
            raise ValueError(f"config: got {type(config).__name__}, expected a "
                             f"{self.config_class.__name__}")
        self.state_dim, self.action_dim = int(state_dim), int(action_dim)
        self.n_members = self.config.ensemble_size
        in_dim, out_dim = self.state_dim + self.action_dim, self.state_dim + 2
        self.net = self.build_net(in_dim, out_dim)
        self.input_scaler = Standardizer(in_dim)
        self.target_scaler = Standardizer(out_dim)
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
        for net in self.nets():
            net.to("cpu")
            net.reset_parameters(self.config.init, g, self.config.init_std)
            net.to(device)

    def make_net(self, in_dim: int, out_dim: int) -> nn.Module:
        """One MLP of the configured sizes: a `DynamicsNet`, or an `EnsembleNet` of E."""
        c = self.config
        if self.n_members == 1:
            return DynamicsNet(in_dim, out_dim, c.hidden_sizes, c.activation)
        return EnsembleNet(self.n_members, in_dim, out_dim, c.hidden_sizes, c.activation)

    def build_net(self, in_dim: int, out_dim: int) -> nn.Module:
        """The network f_theta; a subclass may split it into several (see `nets`)."""
        return self.make_net(in_dim, out_dim)

    def net_names(self) -> list[str]:
        """The attribute names of the model's networks, in the order they are initialised."""
        return ["net"]

    def nets(self) -> list[nn.Module]:
        return [getattr(self, name) for name in self.net_names()]

    # ------------------------------------------------------------------ eq. 5
    def training_pairs(self, states, actions, next_states, rewards, costs):
        """Network inputs (s_t, a_t) ``[N, S + A]`` and raw targets (s_{t+1} - s_t, r_t,
        c_t) ``[N, S + 2]`` (eq. 5: the network learns the change of state); a classifier
        learns the label c_t > 0."""
        x = np.concatenate([states, actions], axis=1).astype(np.float32)
        cost_target = (costs > 0).astype(np.float32) if self.classifier else costs
        y = np.concatenate([next_states - states, rewards[:, None], cost_target[:, None]],
                           axis=1).astype(np.float32)
        return x, y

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
        if self.classifier:
            costs = torch.sigmoid(costs)
        return Prediction(next_states, out[..., s], costs)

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
        single = type(self)(self.state_dim, self.action_dim,
                            self.config.replace(ensemble_size=1), device=self.device)
        for name in self.net_names():
            setattr(single, name, getattr(self, name).member(e))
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
        save_checkpoint(path, {"config": self.config.to_dict(), "state_dim": self.state_dim,
                               "action_dim": self.action_dim, "n_fits": self.n_fits,
                               "state_dict": state, **self.extra_state()})

    def extra_state(self) -> dict:
        """What a subclass saves beside the weights (entries of the checkpoint)."""
        return {}

    def load_extra_state(self, payload: dict) -> None:
        """Restore what `extra_state` saved, before the weights are loaded."""

    @classmethod
    def load(cls, path, device="auto") -> DynamicsModel:
        """Rebuild a saved model; predicts bit-for-bit as the saved one did on the same device.

        ``device`` defaults to ``auto`` (CUDA when present), so a model trained on a GPU
        loads on a laptop; pass ``None`` to use the device named in the saved config.
        """
        payload = load_checkpoint(path)
        try:
            config = cls.config_class.from_dict(payload["config"])
            model = cls(payload["state_dim"], payload["action_dim"], config, device="cpu")
            model.load_extra_state(payload)
            model.load_state_dict(payload["state_dict"])
        except (KeyError, ValueError, RuntimeError, TypeError) as err:
            raise CheckpointError(f"checkpoint {str(path)!r} does not match a "
                                  f"{cls.__name__} ({type(err).__name__}: {err})") from err
        model.n_fits = int(payload.get("n_fits", 0))
        return model.to(resolve_device(config.device if device is None else device))
