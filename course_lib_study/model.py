"""The study's learned model: the core `DynamicsModel` with networks of its own for the
reward and the cost, and a cost that reads the next state.

`StudyModelConfig` adds the study's model levers to the core `ModelConfig`;
`StudyModel` builds them through the core model's extension points (`build_net`,
`net_names`, `predict`, `fit`), so the core's eq. 5, scalers and checkpoints are reused
as they are.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass

import torch
from torch import nn

from course_lib.models import DynamicsModel, ModelConfig
from course_lib.protocols import Prediction
from course_lib.validation import check_bool, check_choice, check_int, check_ints, check_number

COST_INPUTS = ("state_action", "next_state", "state_features")


@dataclass
class StudyModelConfig(ModelConfig):
    """`ModelConfig` with the study's model levers.

    separate_reward, separate_cost: the reward (the cost) gets a network of its own, with
        the same hidden sizes, instead of being 1 of S + 2 targets of the shared one.
    cost_lookahead: n >= 0. The cost target of step t becomes the largest cost of steps
        t..t+n of the same episode: a near-miss label, "a hazard is entered within n
        steps". 0 is the thesis's one-step cost.
    cost_input: ``state_action`` (the thesis: c_t is predicted from (s_t, a_t) like the
        rest), ``next_state``: c_t = g(s_{t+1}), a network of its own fed the next state
        (the predicted one when planning): the Goal1 cost depends on where the robot ends
        up, so g is a far simpler function than one of (s_t, a_t); or ``state_features``:
        c_t = h(s_t[cost_features], a_t), which cannot tell episodes apart by entries the
        cost does not depend on.
    cost_features: the state entries g / h read (None: all of them, ``next_state`` only).
    cost_rotations: with ``next_state`` features that form one circular lidar, train g on
        every rotation of it (being in a hazard does not depend on where around the robot
        it lies, so this is a symmetry, not a guess).
    onpolicy_repeat: rows collected by MPC (loop iteration >= 2) appear this many times in
        the training split (1 = every row once, the thesis).
    """

    separate_reward: bool = False
    separate_cost: bool = False
    cost_lookahead: int = 0
    cost_input: str = "state_action"
    cost_features: tuple[int, ...] | None = None
    cost_rotations: bool = False
    onpolicy_repeat: int = 1

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("separate_reward", "separate_cost", "cost_rotations"):
            check_bool(name, getattr(self, name))
        check_int("cost_lookahead", self.cost_lookahead, 0)
        check_int("onpolicy_repeat", self.onpolicy_repeat, 1)
        check_choice("cost_input", self.cost_input, COST_INPUTS)
        if self.cost_features is not None:
            self.cost_features = check_ints("cost_features", self.cost_features, 0, "None or "
                                            "a non-empty sequence of state indices >= 0")
            if self.cost_input == "state_action":
                raise ValueError("cost_features: only used with cost_input='next_state' or "
                                 "'state_features'; got cost_input='state_action'")
        if self.cost_input == "state_features" and self.cost_features is None:
            raise ValueError("cost_features: cost_input='state_features' needs the state "
                             "entries the cost net reads; got cost_features=None")
        if self.cost_input == "state_features" and self.cost_rotations:
            raise ValueError("cost_rotations: only with cost_input='next_state' (rolling a "
                             "lidar is no symmetry once the velocity and the action are "
                             "inputs too); got cost_input='state_features'")
        if self.cost_rotations and self.cost_features is None:
            raise ValueError("cost_rotations: needs cost_features (the lidar's entries, in "
                             "bin order); got cost_features=None")

    def to_dict(self) -> dict:
        d = super().to_dict()
        if self.cost_features is not None:
            d["cost_features"] = list(self.cost_features)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> StudyModelConfig:
        d = dict(d)
        if d.get("cost_features") is not None:
            d["cost_features"] = tuple(d["cost_features"])
        return super().from_dict(d)

    @classmethod
    def of(cls, core: ModelConfig, **levers) -> StudyModelConfig:
        """The core settings ``core`` with the study's ``levers``."""
        return cls(**{f.name: getattr(core, f.name) for f in dataclasses.fields(core)},
                   **levers)


class SplitNet(nn.Module):
    """Separate networks behind one output (delta s, r, c), as a single `DynamicsNet` (or
    `EnsembleNet`: the last axis is the output either way) would give it.

    ``main`` predicts the state columns and whichever of reward and cost has no network of
    its own; ``reward`` / ``cost`` (or None) predict one column each. In a shared network
    the reward and the cost are 2 of S + 2 equally weighted targets (2 of 74 on the Car),
    so their gradients are a small share of the loss; their own networks learn them fully.
    """

    def __init__(self, main: nn.Module, reward: nn.Module | None = None,
                 cost: nn.Module | None = None):
        super().__init__()
        self.main, self.reward, self.cost = main, reward, cost

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.main(x)
        cols = [out[..., : out.shape[-1] - (self.reward is None) - (self.cost is None)]]
        rest = out[..., cols[0].shape[-1]:]
        parts = iter(rest.split(1, dim=-1))
        cols.append(self.reward(x) if self.reward is not None else next(parts))
        cols.append(self.cost(x) if self.cost is not None else next(parts))
        return torch.cat(cols, dim=-1)

    def reset_parameters(self, scheme: str, generator: torch.Generator, std: float = 0.01) -> None:
        for net in (self.main, self.reward, self.cost):
            if net is not None:
                net.reset_parameters(scheme, generator, std)

    def member(self, e: int) -> SplitNet:
        return SplitNet(*(None if n is None else n.member(e)
                          for n in (self.main, self.reward, self.cost)))


class StudyModel(DynamicsModel):
    """`DynamicsModel` with the levers of `StudyModelConfig`.

    ``separate_reward`` / ``separate_cost`` give those columns networks of their own
    (`SplitNet`; the output layout is unchanged). With ``cost_input`` ``"next_state"`` a
    further network ``cost_net`` computes the cost from the next state (the predicted one
    in `predict`), with ``"state_features"`` from chosen entries of the current state and
    the action; the main network's own cost column is then trained but not used.
    ``value``: a `course_lib_study.value.ValueFunction` fitted after the model (or None),
    saved with it.
    """

    config_class = StudyModelConfig
    cost_margin = 0.0  # set only on a planning copy, by `with_cost_margin`

    def build_net(self, in_dim: int, out_dim: int) -> nn.Module:
        """The main network (a `SplitNet` when reward or cost have their own) and, with a
        cost input other than (s, a), the cost net ``cost_net``."""
        c = self.config
        self.value = None
        self.cost_net = None
        if c.separate_reward or c.separate_cost:  # reward and/or cost from their own nets
            own = int(c.separate_reward) + int(c.separate_cost)
            net = SplitNet(self.make_net(in_dim, out_dim - own),
                           self.make_net(in_dim, 1) if c.separate_reward else None,
                           self.make_net(in_dim, 1) if c.separate_cost else None)
        else:
            net = self.make_net(in_dim, out_dim)
        if c.cost_input in ("next_state", "state_features"):
            feats = c.cost_features if c.cost_features is not None else range(self.state_dim)
            idx = torch.as_tensor(list(feats), dtype=torch.long)
            if int(idx.max()) >= self.state_dim:
                raise ValueError(f"cost_features: got index {int(idx.max())}, expected indices "
                                 f"below state_dim = {self.state_dim}")
            self.register_buffer("cost_idx", idx)
            width = len(idx) + (self.action_dim if c.cost_input == "state_features" else 0)
            self.cost_net = self.make_net(width, 1)
        return net

    def net_names(self) -> list[str]:
        return ["net"] + (["cost_net"] if self.cost_net is not None else [])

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

    @torch.no_grad()
    def predict(self, states: torch.Tensor, actions: torch.Tensor) -> Prediction:
        pred = super().predict(states, actions)
        if self.cost_net is None:
            return pred
        states, actions = self._check_batch(states, actions)
        # g(s_{t+1}) on the predicted next state, or h(s_t, a_t)
        z = self.cost_net(self.cost_net_inputs(states, actions, pred.next_states))[..., 0]
        costs = z if self.classifier else z * self.target_scaler.inverse_scale[-1] + \
            self.target_scaler.mean[-1]
        if self.classifier:
            costs = torch.sigmoid(costs)
        return Prediction(pred.next_states, pred.rewards, costs)

    def with_cost_margin(self, margin: float) -> StudyModel:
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
        margin = check_number("cost_margin", margin, 0)
        clone = copy.copy(self)  # shares parameters and buffers; only the margin differs
        clone.__dict__["cost_margin"] = margin
        return clone

    def fit(self, data, epochs: int | None = None, warm_start: bool = True,
            progress: bool = True, seed: int | None = None):
        """The core fit, with the cost net, near-miss labels, on-policy repeats and
        rotations (`course_lib_study.training.fit`)."""
        from course_lib_study.training import fit

        return fit(self, data, epochs=epochs, warm_start=warm_start, progress=progress,
                   seed=seed)

    def extra_state(self) -> dict:
        return {"value": self.value.settings() if self.value is not None else None}

    def load_extra_state(self, payload: dict) -> None:
        if payload.get("value"):  # the value past the horizon, when one was fitted
            from course_lib_study.value import ValueFunction

            self.value = ValueFunction(**payload["value"])
