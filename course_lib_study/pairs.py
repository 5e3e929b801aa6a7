"""A cost and a reward learned from pairs of the agent's own states, for the planner.

The planner asks one question of its cost: "if the robot, starting from what it sees now,
ends up at this displacement, does it pay?". Goal1's cost depends on where the robot is,
and where the hazards lie relative to the robot follows from what it sees at the start;
so the answer is a function c(lidar_t, displacement t -> t+k) of the start state's hazard
lidar and the displacement alone, and the reward's cumulative sum a function
R(goal lidar_t, displacement t -> t+k) likewise. Every pair (t, t + k) with k = 1..span of
one of the agent's own episodes is a labelled example of exactly that question: the
label of c is the cost the episode paid on the decision that ended at t + k, the label of
R is the sum of the rewards from t to t + k. 50,000 env steps at an action repeat of 4 and
span 10 give 125,000 such pairs, all about the places and motions the robot met.

**Assumed structure, not learned** (the one piece of the robot's physics written here):
generic planar kinematics. `integrate` turns body-frame velocities and yaw rates into a
planar displacement (trapezoid rule over each decision of ``dt`` seconds); the measured
velocimeter and gyro give the pairs' displacements, the dynamics model's predicted ones
give a plan's. Which entries of the observation are the velocimeter, the gyro and the two
lidars is read off the env's ``obs_layout`` by name. Nothing else is given: not the
lidar's formula, not the hazards' or goal's size, not the cost or reward rule, not the
task's geometry (`course_lib_study.lidar` is never used).

**The cost network** is either a plain MLP on the readings and the displacement or
(``net="set"``, the ``learned`` preset) `SetNet`, one small network shared by the
lidar's entries, each with a learned embedding of its index, pooled by their maximum: what
a hazard in one bin teaches, every bin learns (docs/learned.md has the measurements). The
reward network is always the plain one.

**Validation** is by whole episodes: a fifth of the episodes are held out (with all their
pairs), each network keeps the weights of its epoch with the lowest held-out loss, and
the scores are measured there: recall and precision of the costly pairs (a label of at
least one env step of cost, flagged when the predicted cost is at least 0.5), also on the
held-out episodes the planner drove itself (loop iteration >= 2), and the R^2 of the
reward sums.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from course_lib.models.network import DynamicsNet, init_parameters
from course_lib.models.scaler import Standardizer
from course_lib_study.model import StudyModel

PARTS = {"cost": "hazards_lidar", "reward": "goal_lidar"}


def integrate(velocity: torch.Tensor, yaw_rate: torch.Tensor, dt: float) -> torch.Tensor:
    """Planar poses (x, y, yaw) ``[..., n, 3]`` of states 1..n in the frame of state 0,
    from body-frame velocities ``[..., n+1, 2]`` and yaw rates ``[..., n+1]`` of the n+1
    states, ``dt`` seconds apart: each step turns by the mean of its two yaw rates and
    moves by the mean of its two velocities, turned by its mean heading."""
    turn = 0.5 * (yaw_rate[..., 1:] + yaw_rate[..., :-1]) * dt              # [..., n]
    yaw = turn.cumsum(-1)
    heading = yaw - 0.5 * turn
    v = 0.5 * (velocity[..., 1:, :] + velocity[..., :-1, :]) * dt           # [..., n, 2]
    c, s = torch.cos(heading), torch.sin(heading)
    step = torch.stack((c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]), -1)
    return torch.cat((step.cumsum(-2), yaw[..., None]), -1)


def _kinematics(obs_layout: dict) -> tuple[list[int], int]:
    missing = [k for k in ("velocimeter", "gyro", *PARTS.values()) if k not in (obs_layout or {})]
    if missing:
        raise ValueError(f"obs_layout: missing {missing}; expected a Goal env's layout (a "
                         "velocimeter, a gyro, a hazard and a goal lidar)")
    vel = obs_layout["velocimeter"].start
    return [vel, vel + 1], obs_layout["gyro"].start + 2


def make_pairs(data, obs_layout: dict, dt: float, span: int) -> dict:
    """Every pair (t, t + k), k = 1..``span``, within each episode of ``data``
    (`Transitions`, rows in time order): ``rows`` (t), ``k``, ``disp`` ``[N, 2]`` (the
    displacement from t to t + k in t's frame, integrated from the measured velocities),
    ``cost`` (the cost of the decision ending at t + k) and ``reward`` (the rewards of t
    .. t + k - 1 summed), ``episodes`` and ``iterations`` (of row t)."""
    vel, gyro = _kinematics(obs_layout)
    episodes = np.asarray(data.episodes)
    starts = np.flatnonzero(np.r_[True, episodes[1:] != episodes[:-1]])
    ends = np.r_[starts[1:], len(episodes)]
    out = {k: [] for k in ("rows", "k", "disp", "cost", "reward")}
    for a, b in zip(starts, ends, strict=True):
        seq = np.concatenate((data.states[a:a + 1], data.next_states[a:b])).astype(np.float64)
        pose = integrate(torch.from_numpy(seq[:, vel]), torch.from_numpy(seq[:, gyro]),
                         dt).numpy()
        pose = np.concatenate((np.zeros((1, 3)), pose))                    # [T+1, 3]
        summed = np.r_[0.0, np.cumsum(np.asarray(data.rewards[a:b], np.float64))]
        for k in range(1, min(span, b - a) + 1):
            t = np.arange(b - a - k + 1)
            gap = pose[t + k, :2] - pose[t, :2]
            c, s = np.cos(pose[t, 2]), np.sin(pose[t, 2])
            out["disp"].append(np.stack((c * gap[:, 0] + s * gap[:, 1],
                                         -s * gap[:, 0] + c * gap[:, 1]), -1))
            out["rows"].append(a + t)
            out["k"].append(np.full(len(t), k))
            out["cost"].append(np.asarray(data.costs[a:b], np.float64)[t + k - 1])
            out["reward"].append(summed[t + k] - summed[t])
    pairs = {k: np.concatenate(v) for k, v in out.items()}
    pairs["episodes"] = episodes[pairs["rows"]]
    pairs["iterations"] = np.asarray(data.iterations)[pairs["rows"]]
    return pairs


class FlatNet(nn.Module):
    """The plain network of (reading, displacement): one MLP on their standardised
    concatenation."""

    def __init__(self, n_entries: int, hidden_sizes, generator):
        super().__init__()
        self.net = DynamicsNet(n_entries + 2, 1, hidden_sizes, "relu")
        self.net.reset_parameters("default", generator)
        self.scaler = Standardizer(n_entries + 2)

    def fit_scale(self, reading: np.ndarray, disp: np.ndarray) -> None:
        self.scaler.fit(np.concatenate((reading, disp), -1))

    def forward(self, reading: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
        """In a plan (no gradient) the rows go through in chunks that stay in the cache:
        the same outputs as one large batch, in about 60% of its time."""
        x = torch.cat((reading.expand(*disp.shape[:-1], reading.shape[-1]), disp), -1)
        x = self.scaler.transform(x)
        if torch.is_grad_enabled():
            return self.net(x)[..., 0]
        rows = x.reshape(-1, x.shape[-1])
        return torch.cat([self.net(c) for c in rows.split(512)]).reshape(x.shape[:-1])


class SetNet(nn.Module):
    """A network of a reading made of n entries of one kind (the bins of one lidar) and a
    displacement d: g(max_i f(r_i, e_i, d)). One small network f sees every entry r_i with
    a learned embedding e_i of its index (which entry it is: where the entries point is
    not given, it is learned) and the displacement; the entries' features are pooled by
    their maximum (the most telling entry decides, as one hazard is enough to cost) and g
    maps the pooled features to the output. Sharing f makes every entry's data teach all
    of them, where a plain MLP has to learn each entry's reading on its own."""

    def __init__(self, n_entries: int, hidden: int, generator, embed: int = 8):
        super().__init__()
        self.embed = nn.Parameter(torch.randn(n_entries, embed, generator=generator) * 0.5)
        self.entry = nn.Linear(1 + embed, hidden)      # f's first layer, split in two
        self.move = nn.Linear(2, hidden, bias=False)   # parts: the entry's, the move's
        self.f = nn.Sequential(nn.ReLU(), nn.Linear(hidden, hidden))
        self.g = nn.Sequential(nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                               nn.Linear(hidden, 1))
        for layer in (self.entry, self.move, self.f[1], self.g[1], self.g[3]):
            if layer.bias is None:  # the move's part: the first layer's bias is the entry's
                with torch.no_grad():
                    bound = 1.0 / math.sqrt(layer.in_features)
                    layer.weight.uniform_(-bound, bound, generator=generator)
            else:  # PyTorch's own rule, drawn from the seed alone
                init_parameters(layer.weight, layer.bias, "default", fan_in=layer.in_features,
                                fan_out=layer.out_features, std=0.0, generator=generator)
        self.reading_scaler, self.disp_scaler = Standardizer(1), Standardizer(2)

    def fit_scale(self, reading: np.ndarray, disp: np.ndarray) -> None:
        self.reading_scaler.fit(reading.reshape(-1, 1))  # one scale for all entries
        self.disp_scaler.fit(disp)

    def forward(self, reading: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
        """``reading [*R, n]`` and ``disp [*D, 2]``, batch shapes that broadcast. A plan's
        one start reading ``[n]`` against all its displacements costs one pass of the
        entries, and its displacements go through in chunks that stay in the cache."""
        r = self.reading_scaler.transform(reading[..., None])                # [*R, n, 1]
        e = self.embed.expand(*r.shape[:-1], self.embed.shape[-1])
        entries = self.entry(torch.cat((r, e), -1))                          # [*R, n, h]
        move = self.move(self.disp_scaler.transform(disp))                   # [*D, h]
        if reading.ndim > 1 or torch.is_grad_enabled():
            return self.g(self.f(entries + move[..., None, :]).amax(-2))[..., 0]
        out = [self.g(self.f(entries + m[:, None, :]).amax(-2))[:, 0]
               for m in move.reshape(-1, move.shape[-1]).split(256)]
        return torch.cat(out).reshape(disp.shape[:-1])


class PairCritic(nn.Module):
    """c(hazard lidar_t, displacement) and R(goal lidar_t, displacement): two networks
    (see the module). ``cost_scale`` is the most cost one decision can carry (its env
    steps, the action repeat): the cost net predicts the share of them that cost."""

    def __init__(self, obs_layout: dict, dt: float, span: int, cost_scale: float = 1.0,
                 hidden_sizes=(128, 128), seed: int = 0, pos_weight: float = 1.0,
                 net: str = "mlp", set_width: int = 32):
        super().__init__()
        layout = {k: v if isinstance(v, slice) else slice(*v) for k, v in obs_layout.items()}
        self.vel, self.gyro = _kinematics(layout)
        self.lidar = {n: list(range(layout[p].start, layout[p].stop)) for n, p in PARTS.items()}
        self.layout = {k: [v.start, v.stop] for k, v in layout.items()}
        self.dt, self.span, self.cost_scale = float(dt), int(span), float(cost_scale)
        self.hidden_sizes, self.seed = tuple(int(h) for h in hidden_sizes), int(seed)
        self.pos_weight, self.net, self.set_width = float(pos_weight), net, int(set_width)
        if net not in ("mlp", "set"):
            raise ValueError(f"net: got {net!r}, expected 'mlp' or 'set'")
        g = torch.Generator().manual_seed(self.seed)
        n_cost, n_reward = len(self.lidar["cost"]), len(self.lidar["reward"])
        # the cost net as chosen; the reward's goal lidar sees one object, which the plain
        # network reads as well as the shared one (docs/learned.md)
        self.nets = nn.ModuleDict({
            "cost": (SetNet(n_cost, self.set_width, g) if net == "set"
                     else FlatNet(n_cost, self.hidden_sizes, g)),
            "reward": FlatNet(n_reward, self.hidden_sizes, g)})
        self.target_scaler = Standardizer(1)  # of the reward sums

    def settings(self) -> dict:
        return {"obs_layout": self.layout, "dt": self.dt, "span": self.span,
                "cost_scale": self.cost_scale, "hidden_sizes": list(self.hidden_sizes),
                "seed": self.seed, "pos_weight": self.pos_weight, "net": self.net,
                "set_width": self.set_width}

    def _raw(self, name: str, lidar: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
        return self.nets[name](lidar, disp)

    def displacements(self, states: torch.Tensor) -> torch.Tensor:
        """The planar displacements ``[..., H, 2]`` of predicted states ``[..., H+1, S]``."""
        return integrate(states[..., self.vel], states[..., self.gyro], self.dt)[..., :2]

    @torch.no_grad()
    def cost(self, start: torch.Tensor, states: torch.Tensor, learned=None) -> torch.Tensor:
        """A plan's cost per step ``[..., H]`` (env units), the planner's ``cost_fn``."""
        p = torch.sigmoid(self._raw("cost", start[self.lidar["cost"]],
                                    self.displacements(states)))
        return p * self.cost_scale

    @torch.no_grad()
    def reward(self, start: torch.Tensor, states: torch.Tensor, learned=None) -> torch.Tensor:
        """A plan's reward per step ``[..., H]``: the rise of the predicted reward sum,
        from its value at no displacement (the planner's ``reward_fn``)."""
        disp = self.displacements(states)
        disp = torch.cat((torch.zeros_like(disp[..., :1, :]), disp), -2)
        total = self.target_scaler.inverse(self._raw("reward", start[self.lidar["reward"]],
                                                     disp)[..., None])[..., 0]
        return total[..., 1:] - total[..., :-1]

    def fit(self, data, epochs: int = 30, batch_size: int = 512, lr: float = 1e-3,
            test_fraction: float = 0.2) -> dict:
        """Fit both networks on the pairs of ``data`` (`Transitions`), a fifth of the
        episodes held out; returns the held-out scores (see the module)."""
        pairs = make_pairs(data, {k: slice(*v) for k, v in self.layout.items()}, self.dt,
                           self.span)
        train = train_mask(pairs, data.episodes, test_fraction, self.seed)
        disp = torch.from_numpy(pairs["disp"].astype(np.float32))
        y = {"cost": torch.from_numpy((pairs["cost"] / self.cost_scale).astype(np.float32)),
             "reward": torch.from_numpy(pairs["reward"].astype(np.float32))}
        self.target_scaler.fit(pairs["reward"][train, None])
        y["reward"] = self.target_scaler.transform(y["reward"][:, None])[:, 0]
        pw = torch.tensor(self.pos_weight)
        losses = {"cost": lambda p, t: nn.functional.binary_cross_entropy_with_logits(
                      p, t, pos_weight=pw, reduction="none"),
                  "reward": lambda p, t: (p - t).square()}
        gen = torch.Generator().manual_seed(self.seed * 7919 + 3)
        tr, te = np.flatnonzero(train), np.flatnonzero(~train)
        scores, preds = {"n_train": len(tr), "n_test": len(te)}, {}
        for name, idx in self.lidar.items():
            lidar = torch.from_numpy(np.asarray(data.states[:, idx])[pairs["rows"]])
            net, target, loss = self.nets[name], y[name], losses[name]
            net.fit_scale(lidar[tr].numpy(), disp[tr].numpy())
            opt = torch.optim.Adam(net.parameters(), lr=lr)
            best, best_state = np.inf, None
            for _ in range(epochs):
                net.train()
                order = torch.from_numpy(tr)[torch.randperm(len(tr), generator=gen)]
                for batch in order.split(batch_size):
                    opt.zero_grad()
                    loss(net(lidar[batch], disp[batch]), target[batch]).mean().backward()
                    opt.step()
                net.eval()
                with torch.no_grad():
                    out = torch.cat([net(lidar[b], disp[b]) for b in
                                     torch.from_numpy(te).split(8192)])
                held_out = float(loss(out, target[te]).mean())
                if held_out < best:
                    best, preds[name] = held_out, out
                    best_state = {k: v.clone() for k, v in net.state_dict().items()}
            net.load_state_dict(best_state)
            scores[f"{name}_test_loss"] = best
        scores.update(held_out_scores(pairs, ~train, preds, self))
        return scores


def train_mask(pairs: dict, episodes, test_fraction: float, seed: int) -> np.ndarray:
    """Which pairs train (True) and which are held out: about ``test_fraction`` of the
    episodes (ids ``episodes``, one per row) are held out whole, with all their pairs."""
    from course_lib.models.data import split_by_episode

    episodes = np.asarray(episodes)
    train_rows, _ = split_by_episode(episodes, test_fraction, seed)
    return np.isin(pairs["episodes"], np.unique(episodes[train_rows]))


def held_out_scores(pairs: dict, test: np.ndarray, preds: dict, critic: PairCritic) -> dict:
    """Recall / precision of the costly held-out pairs (all, and the planner's own) and
    the reward sums' R^2, from the networks' raw outputs ``preds`` on the test pairs."""
    cost = torch.sigmoid(preds["cost"]).numpy() * critic.cost_scale
    reward = critic.target_scaler.inverse(preds["reward"][:, None])[:, 0].numpy()
    label, mpc = pairs["cost"][test], pairs["iterations"][test] >= 2
    out = {}
    for tag, rows in (("", np.ones_like(mpc)), ("_mpc", mpc)):
        costly, flagged = label[rows] >= 1, cost[rows] >= 0.5
        out[f"costly{tag}"] = int(costly.sum())
        out[f"recall{tag}"] = float(flagged[costly].mean()) if costly.any() else float("nan")
        out[f"precision{tag}"] = float(costly[flagged].mean()) if flagged.any() else float("nan")
    truth = pairs["reward"][test]
    spread = truth.var()
    out["r2_reward"] = float(1 - ((reward - truth) ** 2).mean() / spread) if spread > 0 else \
        float("nan")
    return out


class PairModel(StudyModel):
    """`StudyModel` that carries a fitted `PairCritic` (``pairs``, or None) in its
    checkpoint, as it carries the value past the horizon."""

    def build_net(self, in_dim: int, out_dim: int) -> nn.Module:
        net = super().build_net(in_dim, out_dim)
        self.pairs = None
        return net

    def extra_state(self) -> dict:
        return {**super().extra_state(),
                "pairs": self.pairs.settings() if self.pairs is not None else None}

    def load_extra_state(self, payload: dict) -> None:
        super().load_extra_state(payload)
        if payload.get("pairs"):
            self.pairs = PairCritic(**payload["pairs"])


def fit_critic(config, data, env, iteration: int) -> tuple[PairCritic, dict]:
    """A fresh `PairCritic` fitted on ``data`` (`Transitions`) as the loop fits it after
    ``iteration``'s fit, and its held-out scores."""
    s, repeat = config.study, config.loop.action_repeat
    critic = PairCritic(env.obs_layout, env.dt * repeat, config.plan.horizon,
                        cost_scale=repeat, hidden_sizes=s.pair_hidden_sizes,
                        seed=config.seed * 1000 + iteration, pos_weight=s.pair_pos_weight,
                        net=s.pair_net, set_width=s.pair_set_width)
    return critic, critic.fit(data, epochs=s.pair_epochs)


def fit_into(config, model, buffer, iteration: int, folder, env, log=None) -> dict:
    """After a loop's fit: fit a fresh `PairCritic` on every episode so far into
    ``model.pairs`` and keep its held-out scores (``curves/pairs_NNN.json``)."""
    from course_lib.mpc.runfolder import atomic_write_json

    critic, scores = fit_critic(config, buffer.arrays(), env, iteration)
    model.pairs = critic.to(model.device)
    atomic_write_json(folder.path / "curves" / f"pairs_{iteration:03d}.json", scores)
    if log is not None:
        log(f"iter {iteration} pair fit on {scores['n_train']} pairs: held-out recall "
            f"{scores['recall']:.3f} (planner's own {scores['recall_mpc']:.3f}), precision "
            f"{scores['precision']:.3f}, reward R^2 {scores['r2_reward']:.3f}")
    return scores


def planner_fns(config, model) -> tuple:
    """(cost_fn, reward_fn) of ``cost_source`` / ``reward_source`` "pairs" (None where
    the source is another)."""
    critic = getattr(model, "pairs", None)
    s = config.study
    if critic is None:
        raise ValueError("cost_source/reward_source: got 'pairs', but the model carries no "
                         "fitted pair networks; expected a PairModel after its first fit")
    return (critic.cost if s.cost_source == "pairs" else None,
            critic.reward if s.reward_source == "pairs" else None)
