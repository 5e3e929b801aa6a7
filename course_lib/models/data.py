"""Transition data for model learning: the replay buffer, the 80/20 split, random data.

The thesis gathers D = {s_t, a_t, s_{t+1}, r, c} (2.5.1), first with random actions, later
with the MPC agent (3.3), and aggregates every iteration in one replay buffer (Algorithm 4):
the newest data alone made the loss jump at each iteration (Figure 23).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np
from sklearn.model_selection import train_test_split

from course_lib.models.checkpoint import atomic_write
from course_lib.validation import check_int, check_positive

BUFFER_FORMAT_VERSION = 1
_FIELDS = ("states", "actions", "next_states", "rewards", "costs", "dones", "episodes",
           "iterations")


class Transitions(NamedTuple):
    """Arrays of T transitions, oldest first: float32 states [T, S], actions [T, A],
    next_states [T, S], rewards [T], costs [T]; bool dones [T] (terminated or truncated);
    int64 episodes [T] and iterations [T] (which episode and learning-loop iteration)."""

    states: np.ndarray
    actions: np.ndarray
    next_states: np.ndarray
    rewards: np.ndarray
    costs: np.ndarray
    dones: np.ndarray
    episodes: np.ndarray
    iterations: np.ndarray


class ReplayBuffer:
    """Fixed-capacity store of transitions (s, a, s', r, c, done) in float32 (Algorithm 4),
    the oldest overwritten first when full. Each row records its episode (an increasing id)
    and the iteration that collected it (``iteration``, default ``buffer.iteration``), so
    ``arrays(iterations=[k])`` gives "the newest data only" of Algorithm 3."""

    def __init__(self, state_dim: int, action_dim: int, capacity: int = 1_000_000):
        self.state_dim = check_positive("state_dim", state_dim, integer=True)
        self.action_dim = check_positive("action_dim", action_dim, integer=True)
        self.capacity = check_positive("capacity", capacity, integer=True)
        c, s, a = self.capacity, self.state_dim, self.action_dim
        # np.zeros maps untouched pages lazily: memory grows with the data, not the capacity
        self._data = {
            "states": np.zeros((c, s), np.float32), "actions": np.zeros((c, a), np.float32),
            "next_states": np.zeros((c, s), np.float32), "rewards": np.zeros(c, np.float32),
            "costs": np.zeros(c, np.float32), "dones": np.zeros(c, bool),
            "episodes": np.zeros(c, np.int64), "iterations": np.zeros(c, np.int64),
        }
        self._next = 0          # row the next transition goes to
        self._size = 0
        self._episode = 0       # id of the episode being filled by `add`
        self.iteration = 0      # default iteration tag for new data

    def __len__(self) -> int:
        return self._size

    def __repr__(self) -> str:
        return (f"ReplayBuffer(state_dim={self.state_dim}, action_dim={self.action_dim}, "
                f"capacity={self.capacity}, size={self._size})")

    @property
    def nbytes(self) -> int:
        """Bytes the arrays take once filled to capacity."""
        return sum(v.nbytes for v in self._data.values())

    def _check(self, name: str, x, shape: tuple[int, ...]) -> np.ndarray:
        try:
            arr = np.asarray(x, dtype=np.float32)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{name}: could not be read as numbers; expected shape "
                             f"{shape}") from err
        if arr.shape != shape:
            raise ValueError(f"{name}: got shape {arr.shape}, expected {shape}")
        if not np.isfinite(arr).all():
            raise ValueError(f"{name}: contains NaN or inf; expected finite numbers")
        return arr

    def add(self, state, action, next_state, reward, cost, done,
            iteration: int | None = None) -> None:
        """Store one transition; ``done=True`` (terminated or truncated) closes the episode."""
        s = self._check("state", state, (self.state_dim,))
        a = self._check("action", action, (self.action_dim,))
        s1 = self._check("next_state", next_state, (self.state_dim,))
        r, c = float(reward), float(cost)
        if not (np.isfinite(r) and np.isfinite(c)):
            raise ValueError(f"reward, cost: got {r!r}, {c!r}; expected finite numbers")
        it = check_int("iteration", self.iteration if iteration is None else iteration, 0)
        i, d = self._next, self._data
        d["states"][i], d["actions"][i], d["next_states"][i] = s, a, s1
        d["rewards"][i], d["costs"][i], d["dones"][i] = r, c, bool(done)
        d["episodes"][i], d["iterations"][i] = self._episode, it
        self._episode += bool(done)
        self._next = (i + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)

    def add_episode(self, states, actions, next_states, rewards, costs, dones=None,
                    iteration: int | None = None) -> None:
        """Store T consecutive transitions of one episode (arrays [T, S], [T, A], ..., [T]),
        under a new episode id; ``dones`` defaults to True at the last step only."""
        n = len(np.asarray(rewards).reshape(-1))
        if n == 0:
            raise ValueError("rewards: got 0 transitions, expected at least 1")
        s = self._check("states", states, (n, self.state_dim))
        a = self._check("actions", actions, (n, self.action_dim))
        s1 = self._check("next_states", next_states, (n, self.state_dim))
        r = self._check("rewards", np.asarray(rewards).reshape(-1), (n,))
        c = self._check("costs", np.asarray(costs).reshape(-1), (n,))
        if dones is None:
            d = np.zeros(n, bool)
            d[-1] = True
        else:
            d = np.asarray(dones, dtype=bool).reshape(-1)
            if d.shape != (n,):
                raise ValueError(f"dones: got shape {d.shape}, expected ({n},)")
        it = check_int("iteration", self.iteration if iteration is None else iteration, 0)
        if self._size and not self._data["dones"][self._next - 1]:
            self._episode += 1  # a new episode starts even if the previous one was left open
        # episode ids: a new id after every done inside the block
        ep = self._episode + np.concatenate([[0], np.cumsum(d[:-1])])
        self._episode = int(ep[-1] + d[-1])
        values = {"states": s, "actions": a, "next_states": s1, "rewards": r, "costs": c,
                  "dones": d, "episodes": ep, "iterations": np.full(n, it)}
        if n > self.capacity:  # only the newest `capacity` rows can be kept
            values = {k: v[n - self.capacity:] for k, v in values.items()}
            n = self.capacity
        rows = (self._next + np.arange(n)) % self.capacity
        for key, val in values.items():
            self._data[key][rows] = val
        self._next = int((self._next + n) % self.capacity)
        self._size = min(self._size + n, self.capacity)

    def arrays(self, iterations=None) -> Transitions:
        """All stored transitions, oldest first, or only those of ``iterations`` (an int or a
        sequence); before the buffer first wraps, read-only views into it (no copy)."""
        if self._size < self.capacity:
            out = {k: v[: self._size].view() for k, v in self._data.items()}  # views, no copy
            for v in out.values():
                v.flags.writeable = False
        else:
            idx = (self._next + np.arange(self.capacity)) % self.capacity
            out = {k: v[idx] for k, v in self._data.items()}
        if iterations is not None:
            wanted = np.atleast_1d(np.asarray(iterations, dtype=np.int64))
            mask = np.isin(out["iterations"], wanted)
            out = {k: v[mask] for k, v in out.items()}
        return Transitions(**out)

    @property
    def iterations_present(self) -> list[int]:
        """The iteration tags that have data in the buffer, ascending."""
        return np.unique(self._data["iterations"][: self._size]).tolist()

    def save(self, path) -> None:
        """Write the stored transitions to an .npz file (atomically, with a format version)."""
        header = {"format_version": BUFFER_FORMAT_VERSION, "state_dim": self.state_dim,
                  "action_dim": self.action_dim, "capacity": self.capacity,
                  "iteration": self.iteration}
        contents = {k: np.int64(v) for k, v in header.items()} | self.arrays()._asdict()
        atomic_write(path, lambda f: np.savez(f, **contents))

    @classmethod
    def load(cls, path, capacity: int | None = None) -> ReplayBuffer:
        """Read a buffer written by `save`; a wrong or damaged file gives a clear ValueError."""
        path = os.fspath(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                files = dict(z.items())
        except FileNotFoundError:
            raise
        except Exception as err:
            raise ValueError(f"{path}: not a readable replay-buffer .npz file ({err})") from err
        missing = [k for k in ("format_version", "state_dim", "action_dim", *_FIELDS)
                   if k not in files]
        if missing:
            raise ValueError(f"{path}: not a ReplayBuffer file (missing {missing})")
        version = int(files["format_version"])
        if version != BUFFER_FORMAT_VERSION:
            raise ValueError(f"{path}: format_version {version}, expected "
                             f"{BUFFER_FORMAT_VERSION}")
        n = len(files["rewards"])
        cap = capacity or int(files.get("capacity", n))
        buf = cls(int(files["state_dim"]), int(files["action_dim"]), max(cap, 1))
        if n:
            keep = slice(max(0, n - buf.capacity), n)
            for k in _FIELDS:
                buf._data[k][: keep.stop - keep.start] = files[k][keep]
            buf._size = buf._next = keep.stop - keep.start
            buf._next %= buf.capacity
            last = buf._size - 1
            buf._episode = int(buf._data["episodes"][last] + buf._data["dones"][last])
        buf.iteration = int(files.get("iteration", 0))
        return buf


def split_indices(n: int, test_fraction: float = 0.2,
                  seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Seeded random (train_idx, test_idx) of n samples with scikit-learn (thesis: 80/20)."""
    n_test = int(np.ceil(n * test_fraction))
    if not isinstance(n, (int, np.integer)) or n < 2 or n_test < 1 or n - n_test < 1:
        raise ValueError(f"n: got {n!r} transitions, too few to split with test_fraction="
                         f"{test_fraction}; expected at least 2 (and at least one on each side)")
    train, test = train_test_split(np.arange(n), test_size=n_test, random_state=seed, shuffle=True)
    return np.sort(train), np.sort(test)


def split_by_episode(episodes: np.ndarray, test_fraction: float = 0.2,
                     seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Seeded (train_idx, test_idx) that keep each episode (ids ``[n]``) whole on one side,
    about ``test_fraction`` of them held out (scikit-learn's GroupShuffleSplit). A row split
    puts near copies of every test row into training (consecutive steps) and rewards
    memorising where each episode happened; held-out episodes are new places, as the
    planner's own episodes will be."""
    from sklearn.model_selection import GroupShuffleSplit

    episodes = np.asarray(episodes)
    if len(np.unique(episodes)) < 2:
        raise ValueError(f"episodes: got {len(np.unique(episodes))} distinct episode id(s); "
                         "a split by episode needs at least 2 (use test_split='rows')")
    gss = GroupShuffleSplit(n_splits=1, test_size=test_fraction, random_state=seed)
    train, test = next(gss.split(np.zeros(len(episodes)), groups=episodes))
    return np.sort(train), np.sort(test)


def collect_random(env, n_steps: int, seed: int = 0, progress: bool = True,
                   buffer: ReplayBuffer | None = None, iteration: int = 0) -> ReplayBuffer:
    """Store n_steps of uniform random actions in a 6-tuple CMDP env: the first data set of
    Algorithm 3. Actions come from a generator seeded by ``seed``, which also seeds the
    first reset."""
    from tqdm.auto import tqdm

    check_positive("n_steps", n_steps, integer=True)
    space = env.action_space
    low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
    obs, _ = env.reset(seed=seed)
    obs = np.asarray(obs)
    if buffer is None:
        buffer = ReplayBuffer(obs.shape[0], low.shape[0], capacity=int(n_steps))
    rng = np.random.default_rng(seed)
    for _ in tqdm(range(int(n_steps)), desc="random actions", disable=not progress, leave=False):
        action = rng.uniform(low, high)
        next_obs, reward, cost, terminated, truncated, _info = env.step(action)
        done = bool(terminated or truncated)
        buffer.add(obs, action, next_obs, reward, cost, done, iteration=iteration)
        obs = np.asarray(env.reset()[0]) if done else np.asarray(next_obs)
    return buffer
