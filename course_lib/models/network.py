"""The dynamics network of the thesis and its configuration (chapter 2.3-2.5, section 3.4).

`ModelConfig` holds every choice chapter 2 discusses (layer sizes, activation, weight
initialisation, loss, optimizer, learning rate, batch size, epochs); its defaults are the
thesis's numbers. `DynamicsNet` is the multilayer perceptron itself, built from ``nn.Linear``
layers as section 2.5.2 describes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch
from torch import nn

from course_lib.validation import check_positive

ACTIVATIONS = ("relu", "leaky_relu", "sigmoid", "tanh")
INITS = ("default", "xavier", "normal", "zeros")
LOSSES = ("mse", "mae", "huber")
OPTIMIZERS = ("adam", "sgd", "rmsprop")
COST_HEADS = ("regression", "classifier")
COST_INPUTS = ("state_action", "next_state", "state_features")
TEST_SPLITS = ("rows", "episodes")


def _check_choice(name: str, value, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name}: got {value!r}, expected one of {list(choices)}")


@dataclass
class ModelConfig:
    """Hyper-parameters of the learned model; the defaults are the thesis's (section 3.4).

    hidden_sizes: widths of the hidden layers (thesis: 3 x 500).
    activation: ``relu`` (thesis), ``leaky_relu``, ``sigmoid`` or ``tanh`` (section 2.4).
    init: ``default`` (PyTorch's uniform +-sqrt(1/fan_in) for weights and biases, the
        thesis's choice), ``xavier`` (eq. 20), ``normal`` (N(0, init_std^2)) or ``zeros``
        (fails to learn on purpose; see `init_parameters`).
    loss: ``mse`` (thesis, eq. 16), ``mae`` (eq. 17) or ``huber`` (eq. 19, with huber_delta).
    optimizer: ``adam`` (thesis), ``sgd`` (with momentum) or ``rmsprop`` (section 2.5.4).
    lr, batch_size, epochs, weight_decay: as named (thesis: 1e-4, 128, 100, 0).
    test_fraction: held-out share of the data (thesis: 0.2, the 80/20 split).
    test_split: ``rows`` (the thesis: a random 20% of the transitions) or ``episodes``
        (whole episodes held out, `split_by_episode`: an honest test of places the model
        has not seen, since neighbouring rows of an episode are near copies).
    cost_head: ``regression`` (the thesis: cost is one more MSE output) or ``classifier``
        (binary cross-entropy on "cost > 0", weighted by cost_pos_weight, or by
        n_safe / n_unsafe of the training split when cost_pos_weight is None).
    ensemble_size: E members, each trained on its own bootstrap (future work, section 4.2).
    separate_reward, separate_cost: the reward (the cost) gets a network of its own, with
        the same hidden sizes, instead of being 1 of S + 2 targets of the shared one.
    cost_lookahead: n >= 0. The cost target of step t becomes the largest cost of steps
        t..t+n of the same episode: a near-miss label, "a hazard is entered within n
        steps". Summed over a plan of H steps it sees about n steps past the horizon
        (a cost-to-go of the data's behaviour, the thesis's first future-work item) and
        it keeps a margin around hazards. 0 is the thesis's one-step cost.
    cost_input: ``state_action`` (the thesis: c_t is predicted from (s_t, a_t) like the
        rest) or ``next_state``: c_t = g(s_{t+1}), a network of its own fed the next state
        (the predicted one when planning). The Goal1 cost depends on where the robot ends
        up, so g is a far simpler function than one of (s_t, a_t), and it cannot be fooled
        by a speed or an action the data never showed.
        ``state_features``: c_t = h(s_t[cost_features], a_t), a network of its own that
        reads only the chosen entries of the current state, and the action. The cost net
        then cannot tell episodes apart by entries the cost does not depend on (the goal
        lidar, the heading), which a cost net on all of (s, a) learns to do on random data,
        where the robot stays near where each episode put it.
    cost_features: with ``next_state``, the state entries g sees (None: all of them), e.g.
        the hazard lidar's 16 entries; with ``state_features``, the entries h sees.
    cost_rotations: with ``next_state`` cost features that form one circular lidar, True
        trains g on every rotation of it: each epoch rolls each row's bins by a random
        number of positions. Being in a hazard does not depend on where around the robot
        the hazard lies, so this is a symmetry, not a guess; it gives every bin the data of
        all 16 (random data has only a few dozen unsafe samples per bin).
    onpolicy_repeat: rows collected by MPC (loop iteration >= 2) appear this many times
        in the training split, so the states the planner visits weigh more than the
        random data of iteration 1 (1 = every row once, the thesis).
    seed: fixes the initial weights, the split, the bootstrap and the batch order.
    device: ``auto`` (CUDA when present), ``cpu``, ``cuda`` or ``cuda:N``.
    """

    hidden_sizes: tuple[int, ...] = (500, 500, 500)
    activation: str = "relu"
    init: str = "default"
    init_std: float = 0.01
    loss: str = "mse"
    huber_delta: float = 1.0
    optimizer: str = "adam"
    lr: float = 1e-4
    momentum: float = 0.9
    batch_size: int = 128
    epochs: int = 100
    weight_decay: float = 0.0
    test_fraction: float = 0.2
    test_split: str = "rows"
    cost_head: str = "regression"
    cost_pos_weight: float | None = None
    ensemble_size: int = 1
    bootstrap: bool = True
    separate_reward: bool = False
    separate_cost: bool = False
    cost_lookahead: int = 0
    cost_input: str = "state_action"
    cost_features: tuple[int, ...] | None = None
    cost_rotations: bool = False
    onpolicy_repeat: int = 1
    seed: int = 0
    device: str = "auto"

    def __post_init__(self) -> None:
        sizes = self.hidden_sizes
        if isinstance(sizes, int) or not all(
            isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in sizes
        ):
            raise ValueError(f"hidden_sizes: got {sizes!r}, expected a sequence of positive "
                             "integers such as (500, 500, 500)")
        self.hidden_sizes = tuple(int(h) for h in sizes)
        _check_choice("activation", self.activation, ACTIVATIONS)
        _check_choice("init", self.init, INITS)
        _check_choice("loss", self.loss, LOSSES)
        _check_choice("optimizer", self.optimizer, OPTIMIZERS)
        _check_choice("cost_head", self.cost_head, COST_HEADS)
        _check_choice("cost_input", self.cost_input, COST_INPUTS)
        _check_choice("test_split", self.test_split, TEST_SPLITS)
        if self.cost_features is not None:
            feats = self.cost_features
            if isinstance(feats, (int, str)) or not len(feats) or not all(
                    isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in feats):
                raise ValueError(f"cost_features: got {feats!r}, expected None or a non-empty "
                                 "sequence of state indices >= 0")
            self.cost_features = tuple(int(i) for i in feats)
            if self.cost_input == "state_action":
                raise ValueError("cost_features: only used with cost_input='next_state' or "
                                 "'state_features'; got cost_input='state_action'")
        if self.cost_input == "state_features" and self.cost_features is None:
            raise ValueError("cost_features: cost_input='state_features' needs the state "
                             "entries the cost net reads; got cost_features=None")
        if self.cost_input == "state_features" and self.cost_rotations is True:
            raise ValueError("cost_rotations: only with cost_input='next_state' (rolling a "
                             "lidar is no symmetry once the velocity and the action are "
                             "inputs too); got cost_input='state_features'")
        if self.cost_rotations is True and self.cost_features is None:
            raise ValueError("cost_rotations: needs cost_features (the lidar's entries, in "
                             "bin order); got cost_features=None")
        check_positive("lr", self.lr)
        check_positive("batch_size", self.batch_size, integer=True)
        check_positive("epochs", self.epochs, integer=True)
        check_positive("ensemble_size", self.ensemble_size, integer=True)
        check_positive("init_std", self.init_std)
        check_positive("huber_delta", self.huber_delta)
        if not isinstance(self.weight_decay, (int, float)) or self.weight_decay < 0:
            raise ValueError(f"weight_decay: got {self.weight_decay!r}, expected a number >= 0")
        if not isinstance(self.momentum, (int, float)) or not 0 <= self.momentum < 1:
            raise ValueError(f"momentum: got {self.momentum!r}, expected a number in [0, 1)")
        if not isinstance(self.test_fraction, (int, float)) or not 0 < self.test_fraction < 1:
            raise ValueError(f"test_fraction: got {self.test_fraction!r}, expected a number "
                             "in (0, 1), e.g. 0.2 for the thesis's 80/20 split")
        if self.cost_pos_weight is not None:
            check_positive("cost_pos_weight", self.cost_pos_weight)
        for name in ("separate_reward", "separate_cost", "bootstrap", "cost_rotations"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: got {getattr(self, name)!r}, expected True or False")
        for name, low in (("cost_lookahead", 0), ("onpolicy_repeat", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name}: got {value!r}, expected an integer >= {low}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"seed: got {self.seed!r}, expected a non-negative integer")
        resolve_device(self.device)  # validates the spelling

    def to_dict(self) -> dict:
        """Plain JSON-ready dict (for run folders and checkpoints)."""
        d = dataclasses.asdict(self)
        d["hidden_sizes"] = list(self.hidden_sizes)
        if self.cost_features is not None:
            d["cost_features"] = list(self.cost_features)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ModelConfig:
        """Inverse of `to_dict`; unknown keys raise ValueError naming them."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"ModelConfig: unknown keys {unknown}; expected some of {sorted(names)}")
        d = dict(d)
        if "hidden_sizes" in d:
            d["hidden_sizes"] = tuple(d["hidden_sizes"])
        if d.get("cost_features") is not None:
            d["cost_features"] = tuple(d["cost_features"])
        return cls(**d)

    def replace(self, **changes) -> ModelConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def resolve_device(device) -> torch.device:
    """``auto`` -> CUDA when available, else CPU; any other spelling is passed to torch."""
    if isinstance(device, torch.device):
        return device
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        return torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ValueError(f"device: got {device!r}, expected 'auto', 'cpu', 'cuda' or 'cuda:N'") from err


def make_activation(name: str) -> nn.Module:
    """The nonlinearity of section 2.4 by name."""
    _check_choice("activation", name, ACTIVATIONS)
    return {"relu": nn.ReLU, "leaky_relu": nn.LeakyReLU, "sigmoid": nn.Sigmoid,
            "tanh": nn.Tanh}[name]()


def init_parameters(weight: torch.Tensor, bias: torch.Tensor, scheme: str, *,
                    fan_in: int, fan_out: int, std: float, generator: torch.Generator) -> None:
    """Fill one layer's weight and bias in place (section 2.5.5), drawing from ``generator``.

    ``default`` is PyTorch's own ``nn.Linear`` rule, U(-sqrt(1/fan_in), +sqrt(1/fan_in)) for
    weights and biases, written out so that the seed alone decides it. ``xavier`` keeps the
    variance of activations constant across layers (eq. 20), biases zero. ``normal`` draws
    N(0, std^2). ``zeros`` sets everything to zero and shows why that fails: every hidden
    unit of a layer then computes the same function and receives the same gradient, so the
    units can never become different (the symmetry is never broken). Here it is worse still:
    with all weights zero the hidden activations are constant, the gradient reaching every
    hidden weight is zero, and only the output bias learns, so the network can do no better
    than predicting the mean target whatever the input.
    """
    with torch.no_grad():
        if scheme == "default":
            bound = math.sqrt(1.0 / fan_in)
            weight.uniform_(-bound, bound, generator=generator)
            bias.uniform_(-bound, bound, generator=generator)
        elif scheme == "xavier":
            bound = math.sqrt(6.0 / (fan_in + fan_out))
            weight.uniform_(-bound, bound, generator=generator)
            bias.zero_()
        elif scheme == "normal":
            weight.normal_(0.0, std, generator=generator)
            bias.normal_(0.0, std, generator=generator)
        elif scheme == "zeros":
            weight.zero_()
            bias.zero_()
        else:
            _check_choice("init", scheme, INITS)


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


class DynamicsNet(nn.Module):
    """MLP f_theta: standardised (s, a) -> standardised (delta s, r, c) (thesis 2.5.2, 3.4).

    ``in_dim = S + A`` and ``out_dim = S + 2``; the hidden layers follow ``hidden_sizes``
    with the chosen activation after each. The network sees and returns standardised
    values only; `DynamicsModel` does the (un)standardising and adds the delta back.
    """

    def __init__(self, in_dim: int, out_dim: int, hidden_sizes=(500, 500, 500),
                 activation: str = "relu"):
        super().__init__()
        check_positive("in_dim", in_dim, integer=True)
        check_positive("out_dim", out_dim, integer=True)
        sizes = [in_dim, *hidden_sizes, out_dim]
        layers: list[nn.Module] = []
        for i in range(len(sizes) - 1):
            layers.append(nn.Linear(sizes[i], sizes[i + 1]))
            if i < len(sizes) - 2:
                layers.append(make_activation(activation))
        self.layers = nn.Sequential(*layers)
        self.in_dim, self.out_dim = in_dim, out_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)  # y = f_theta(x), each layer y = x A^T + b (eq. 21)

    def linears(self) -> list[nn.Linear]:
        """The linear layers, input first (for inspection and re-initialisation)."""
        return [m for m in self.layers if isinstance(m, nn.Linear)]

    def reset_parameters(self, scheme: str, generator: torch.Generator, std: float = 0.01) -> None:
        """Re-initialise every layer with `init_parameters`."""
        for lin in self.linears():
            init_parameters(lin.weight, lin.bias, scheme, fan_in=lin.in_features,
                            fan_out=lin.out_features, std=std, generator=generator)
