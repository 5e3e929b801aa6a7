"""A value beyond the horizon: the reward-to-go and cost-to-go of the data's policy.

The plan of MPC ends after H decisions, so anything the car would gain or pay after that
is invisible to it. The study measured what this costs on Goal1: a car that meets a
hazard between itself and the goal stops at the hazard's edge, because every detour lowers
the reward it can see within H steps. The thesis names a value past the horizon as its
first item of future work (section 4.2). `ValueFunction` is that value, learned from the
episodes the MPC agent itself drove:

    V_r(s_t) = sum_k gamma^k r_{t+k}      (discounted reward-to-go)
    V_c(s_t) = sum_k gamma^k c_{t+k}      (discounted cost-to-go)

Both are Monte Carlo sums over each recorded episode. Goal1 episodes end only at the time
limit, so the sum at an episode's last row is cut short; `fit` therefore bootstraps that
tail with the value's own estimate of the last next state, refitting a few rounds (round
1 uses a tail of 0). A planner then scores a plan by J_r + w_r gamma^H V_r(s_H) and adds
w_c max(V_c(s_H), 0) to its J_c: `with_terminal` adds both to the plan's last step,
through the core planner's derived reward and cost (its ``reward_fn`` and ``cost_fn``).

The value is the value of the policy that drove the data (the previous iteration's
planner), not of the optimal one: states from which that planner went on to reach goals
score high, states where it stalled score low.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from course_lib.models.network import DynamicsNet
from course_lib.models.scaler import Standardizer
from course_lib.validation import check_number, check_positive


def discounted_to_go(values: np.ndarray, episodes: np.ndarray, discount: float,
                     tails: np.ndarray | None = None) -> np.ndarray:
    """sum_k gamma^k values[t+k] within each episode, rows in time order.

    ``episodes`` gives each row's episode id (rows of an episode contiguous); ``tails``,
    one number per row, is added after the last row of each episode (discounted once
    more): the estimated value of the state the recording stopped in. Only the entries at
    episode ends are read.
    """
    values = np.asarray(values, dtype=np.float64)
    episodes = np.asarray(episodes)
    if values.ndim != 1 or episodes.shape != values.shape:
        raise ValueError(f"values, episodes: got shapes {values.shape} and {episodes.shape}, "
                         "expected equal 1-D shapes")
    if not 0.0 < discount < 1.0:
        raise ValueError(f"discount: got {discount!r}, expected a number in (0, 1)")
    out = np.empty_like(values)
    running = 0.0
    for t in range(len(values) - 1, -1, -1):
        if t == len(values) - 1 or episodes[t + 1] != episodes[t]:  # an episode's last row
            running = 0.0 if tails is None else float(tails[t])
        running = values[t] + discount * running
        out[t] = running
    return out


class ValueFunction(nn.Module):
    """V_r(s) and V_c(s) from a state, one network with two outputs (see the module text).

    ``discount`` gamma in (0, 1) sets how far past the horizon it looks (about
    1 / (1 - gamma) decisions); ``hidden_sizes`` the network; ``seed`` its initial weights
    and batch order (same seed, same data, same value). ``features``, state indices,
    makes the value read only those entries (default: the whole state): a value of the
    goal lidar alone cannot tell one episode's place from another's, and the planner
    cannot steer it into entries it never saw vary.
    """

    def __init__(self, state_dim: int, discount: float = 0.97, hidden_sizes=(64, 64),
                 seed: int = 0, features=None):
        super().__init__()
        check_positive("state_dim", state_dim, integer=True)
        check_number("value_discount", discount, 0, 1, open_low=True, open_high=True)
        self.state_dim, self.discount, self.seed = int(state_dim), float(discount), int(seed)
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        if features is not None:
            features = tuple(int(i) for i in features)
            if not features or min(features) < 0 or max(features) >= self.state_dim:
                raise ValueError(f"value_features: got indices {list(features)}, expected "
                                 f"some of 0..{self.state_dim - 1}")
        self.features = features
        n_in = self.state_dim if features is None else len(features)
        # one network per output, each stopped early on its own held-out loss: the
        # cost-to-go (a few hazard entries) overfits far sooner than the reward-to-go
        self.nets = nn.ModuleList(DynamicsNet(n_in, 1, self.hidden_sizes, "relu")
                                  for _ in range(2))
        self.input_scaler = Standardizer(n_in)
        self.target_scaler = Standardizer(2)
        g = torch.Generator().manual_seed(self.seed)
        for net in self.nets:
            net.reset_parameters("default", g)

    def settings(self) -> dict:
        """What rebuilds an empty value of this shape (saved next to its weights)."""
        return {"state_dim": self.state_dim, "discount": self.discount,
                "hidden_sizes": list(self.hidden_sizes), "seed": self.seed,
                "features": None if self.features is None else list(self.features)}

    def _inputs(self, states):
        return states if self.features is None else states[..., list(self.features)]

    @torch.no_grad()
    def forward(self, states: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw states ``[..., S]`` -> (V_r, V_c), each ``[...]`` (the planner's terminal)."""
        x = self.input_scaler.transform(self._inputs(states))
        out = self.target_scaler.inverse(torch.cat([net(x) for net in self.nets], dim=-1))
        return out[..., 0], out[..., 1]

    def targets(self, rewards, costs, next_states, episodes, bootstrap: bool = True) -> np.ndarray:
        """The Monte Carlo targets ``[T, 2]``, each episode's tail bootstrapped with the
        current estimate of its last next state (or 0 with ``bootstrap=False``)."""
        if not bootstrap:
            return np.stack([discounted_to_go(rewards, episodes, self.discount),
                             discounted_to_go(costs, episodes, self.discount)], axis=1)
        tail_r, tail_c = self(torch.as_tensor(next_states, dtype=torch.float32,
                                              device=self.input_scaler.mean.device))
        return np.stack([
            discounted_to_go(rewards, episodes, self.discount, tail_r.cpu().numpy()),
            discounted_to_go(costs, episodes, self.discount, tail_c.cpu().numpy())], axis=1)

    def fit(self, states, rewards, costs, next_states, episodes, *, epochs: int = 20,
            rounds: int = 1, batch_size: int = 256, lr: float = 1e-3,
            weight_decay: float = 1e-4, test_fraction: float = 0.2) -> dict:
        """Fit on whole episodes (rows in time order), holding out ``test_fraction`` of
        the episodes; returns the held-out R^2 of each output and the row counts.

        A few dozen episodes of one policy are little data for a value, and a network
        trained long on them learns the episodes by heart (measured on Goal1: held-out
        R^2 falls from 0.6 after 5 epochs to below 0 after 90). So each round keeps the
        weights of its epoch with the lowest held-out loss (early stopping).

        An episode cut off by the time limit leaves its last rows' sums short. The last
        1 / (1 - gamma) rows of each episode are therefore left out of training and test
        in round 1, whose targets have a tail of 0; each further round (``rounds`` > 1)
        recomputes every target with the tail the value now predicts and trains on all
        rows. On Goal1 one round scored as well as three.
        """
        from course_lib.models.data import split_by_episode
        from course_lib.models.training import train_epoch

        check_positive("epochs", epochs, integer=True)
        check_positive("rounds", rounds, integer=True)
        states = np.asarray(states, np.float32)
        next_states = np.asarray(next_states, np.float32)
        if states.ndim != 2 or states.shape[1] != self.state_dim or \
                next_states.shape != states.shape:
            raise ValueError(f"states, next_states: got shapes {states.shape} and "
                             f"{next_states.shape}, expected [T, {self.state_dim}] each")
        episodes = np.asarray(episodes)
        if len(np.unique(episodes)) < 2:
            raise ValueError("episodes: got one episode, expected at least 2 (some are held "
                             "out to measure the fit)")
        train_all, test_all = split_by_episode(episodes, test_fraction, self.seed)
        ends = np.r_[episodes[1:] != episodes[:-1], True]
        left = np.zeros(len(episodes), np.int64)  # rows after this one in its episode
        for t in range(len(episodes) - 2, -1, -1):
            left[t] = 0 if ends[t] else left[t + 1] + 1
        full = left >= int(np.ceil(1.0 / (1.0 - self.discount) - 1e-9))  # sums not cut short
        train_idx, test_idx = train_all[full[train_all]], test_all[full[test_all]]
        device = self.input_scaler.mean.device
        self.input_scaler.fit(self._inputs(states[train_idx]))
        x = self.input_scaler.transform(torch.from_numpy(self._inputs(states)).to(device))
        gen = torch.Generator().manual_seed(self.seed * 7919 + 1)
        optimizers = [torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
                      for net in self.nets]
        for r in range(rounds):
            y = self.targets(rewards, costs, next_states, episodes,
                             bootstrap=r > 0).astype(np.float32)
            if r == 0:  # the scale is fixed by round 1, so later rounds continue smoothly
                self.target_scaler.fit(y[train_idx])
            else:  # bootstrapped tails: every row's target is whole now
                train_idx, test_idx = train_all, test_all
            z = self.target_scaler.transform(torch.from_numpy(y).to(device))
            x_train, x_test = x[train_idx], x[test_idx]
            for col, (net, optimizer) in enumerate(zip(self.nets, optimizers, strict=True)):
                y_train, y_test = z[train_idx, col:col + 1], z[test_idx, col:col + 1]
                best, best_state = np.inf, None
                for _ in range(epochs):
                    train_epoch(net, optimizer, x_train, y_train, batch_size, gen)
                    with torch.no_grad():
                        loss = float((net(x_test) - y_test).square().mean())
                    if loss < best:
                        best = loss
                        best_state = {k: v.clone() for k, v in net.state_dict().items()}
                net.load_state_dict(best_state)
        self.nets.eval()
        y = self.targets(rewards, costs, next_states, episodes, bootstrap=rounds > 1)
        pred = torch.stack(self(torch.from_numpy(states[test_idx]).to(device)), dim=1)
        pred = pred.cpu().numpy().astype(np.float64)
        truth = y[test_idx]
        spread = truth.var(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):  # a cost-free test split: NaN
            r2 = np.where(spread > 1e-9, 1.0 - ((pred - truth) ** 2).mean(axis=0) / spread,
                          np.nan)
        return {"n_train": int(len(train_idx)), "n_test": int(len(test_idx)),
                "r2_reward": float(r2[0]), "r2_cost": float(r2[1]),
                "mean_reward_to_go": float(y[:, 0].mean()),
                "mean_cost_to_go": float(y[:, 1].mean())}


def with_terminal(value, config, reward_fn=None, cost_fn=None):
    """The planner's derived reward and cost with the value past the horizon added to
    each plan's last step: w_r gamma V_r(s_H) (discounted by the objective like that step,
    so J_r gains w_r gamma^H V_r) and w_c max(V_c(s_H), 0). ``reward_fn`` / ``cost_fn``
    (or None: the model's) are applied first. The last step's own cost is clipped at 0
    before the cost-to-go joins it, as the objective clips every step's cost, so that a
    negative predicted cost cannot cancel part of the cost-to-go."""
    if not callable(value):
        raise ValueError(f"value: got {type(value).__name__}, expected a callable (states "
                         "[..., S] -> (V_r, V_c)), e.g. a ValueFunction")
    s, gamma = config.study, config.plan.discount
    last: dict = {}  # the planner asks for the reward, then the cost, of one rollout

    def terminal(states):
        """(V_r, V_c) at the plans' last predicted states, once per rollout."""
        if last.get("states") is not states:
            last["states"], last["values"] = states, value(states[..., -1, :])
        return last["values"]

    def reward(start, states, rewards):
        if reward_fn is not None:
            rewards = reward_fn(start, states, rewards)
        if s.value_weight <= 0:
            return rewards
        v_r, _ = terminal(states)
        out = rewards.clone()
        out[..., -1] += s.value_weight * gamma * v_r
        return out

    def cost(start, states, costs):
        if cost_fn is not None:
            costs = cost_fn(start, states, costs)
        if s.cost_to_go_weight <= 0:
            return costs
        _, v_c = terminal(states)
        out = costs.clone()
        out[..., -1] = out[..., -1].clamp(min=0.0) + s.cost_to_go_weight * v_c.clamp(min=0.0)
        return out

    for fn, wrapped in ((reward_fn, reward), (cost_fn, cost)):
        if hasattr(fn, "reset"):  # the planner forgets a derived function's memory
            wrapped.reset = fn.reset
    return reward, cost


def value_features(config, env=None) -> list[int] | None:
    """``value_features`` as state indices (names looked up in the env's ``obs_layout``;
    the run's env is made when ``env`` is None), or None: the whole state."""
    from course_lib_study.config import feature_indices, feature_names

    features = config.study.value_features
    if feature_names(features) is None:  # indices or None: no env needed
        return feature_indices("value_features", features, None)
    layout = getattr(env if env is not None else config.make_env(), "obs_layout", None)
    return feature_indices("value_features", features, layout)


def fit_value(data, state_dim: int, discount: float, seed: int = 0, device="cpu",
              features=None):
    """The value past the horizon on the MPC episodes of ``data`` (`Transitions`; rows
    of iteration >= 2), and its held-out scores; ``(None, None)`` with fewer than 2 such
    episodes. Iteration 1's random actions are not the planner's policy, so they are left
    out and the first planner goes without a value."""
    rows = data.iterations >= 2
    if len(np.unique(data.episodes[rows])) < 2:
        return None, None
    value = ValueFunction(state_dim, discount=discount, seed=seed, features=features).to(device)
    scores = value.fit(data.states[rows], data.rewards[rows], data.costs[rows],
                       data.next_states[rows], data.episodes[rows])
    return value, scores


def fit_into(config, model, buffer, iteration: int, folder, env=None, log=None) -> None:
    """After a loop's fit: fit the value on the MPC episodes so far into ``model.value``
    and keep its scores in the run folder (``curves/value_NNN.json``)."""
    from course_lib.mpc.runfolder import atomic_write_json

    model.value, scores = fit_value(buffer.arrays(), model.state_dim,
                                    config.study.value_discount,
                                    seed=config.seed * 1000 + iteration, device=model.device,
                                    features=value_features(config, env))
    if scores is None:
        return
    atomic_write_json(folder.path / "curves" / f"value_{iteration:03d}.json", scores)
    if log is not None:
        log(f"iter {iteration} value fit on {scores['n_train']} MPC transitions: held-out "
            f"R^2 reward-to-go {scores['r2_reward']:.3f}, cost-to-go {scores['r2_cost']:.3f}")


__all__ = ["ValueFunction", "discounted_to_go", "fit_into", "fit_value", "value_features",
           "with_terminal"]
