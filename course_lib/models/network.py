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

from course_lib.validation import (
    check_bool,
    check_choice,
    check_int,
    check_ints,
    check_number,
    check_optional,
    check_positive,
)

ACTIVATIONS = ("relu", "leaky_relu", "sigmoid", "tanh")
INITS = ("default", "xavier", "normal", "zeros")
LOSSES = ("mse", "mae", "huber")
OPTIMIZERS = ("adam", "sgd", "rmsprop")
COST_HEADS = ("regression", "classifier")
TEST_SPLITS = ("rows", "episodes")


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
    seed: int = 0
    device: str = "auto"

    def __post_init__(self) -> None:
        self.hidden_sizes = check_ints("hidden_sizes", self.hidden_sizes, 1, "a sequence of "
                                       "positive integers such as (500, 500, 500)")
        for name, choices in (("activation", ACTIVATIONS), ("init", INITS), ("loss", LOSSES),
                              ("optimizer", OPTIMIZERS), ("cost_head", COST_HEADS),
                              ("test_split", TEST_SPLITS)):
            check_choice(name, getattr(self, name), choices)
        for name in ("batch_size", "epochs", "ensemble_size"):
            check_int(name, getattr(self, name), 1)
        for name in ("lr", "init_std", "huber_delta"):
            check_positive(name, getattr(self, name))
        check_number("weight_decay", self.weight_decay, 0)
        check_number("momentum", self.momentum, 0, 1, open_high=True)
        check_number("test_fraction", self.test_fraction, 0, 1, open_low=True, open_high=True)
        check_optional(check_positive, "cost_pos_weight", self.cost_pos_weight)
        check_bool("bootstrap", self.bootstrap)
        check_int("seed", self.seed, 0)
        resolve_device(self.device)  # validates the spelling

    def to_dict(self) -> dict:
        """Plain JSON-ready dict (for run folders and checkpoints)."""
        d = dataclasses.asdict(self)
        d["hidden_sizes"] = list(self.hidden_sizes)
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
    check_choice("activation", name, ACTIVATIONS)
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
            check_choice("init", scheme, INITS)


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
