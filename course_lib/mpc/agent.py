"""The receding-horizon MPC agent and the episode runner of the learning loop (thesis 1.3, 3.3).

`MPCAgent` replans at every decision and applies only the first action of the chosen
sequence (Algorithm 3, lines 4-10). `RandomAgent` is the uniform policy of iteration 1.
`ActionRepeat` holds each action for k env steps, so that one decision (and one model
step) spans k * dt seconds: the lever that lets a short horizon H look far enough ahead.
`run_episode` drives any env with the CMDP 6-tuple step and returns the transitions and the
episode's J_r, J_c and goal count; it never looks inside the env.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from course_lib.envs.wrappers import PassThrough
from course_lib.planners.base import PlanInfo, Planner, check_int


class MPCAgent:
    """Model predictive control: plan H steps ahead, apply the first action, repeat (1.3).

    ``action_space`` (optional) is checked against the planner's bounds, so an agent built
    for one env cannot silently drive another.
    """

    def __init__(self, planner: Planner, action_space=None):
        if not isinstance(planner, Planner):
            raise ValueError(f"planner: got {type(planner).__name__}, expected a Planner")
        if action_space is not None:
            planner.check_action_space(action_space)
        self.planner = planner
        self.last_info: PlanInfo | None = None

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: forget the warm start; with ``seed``, restart the sampling."""
        if seed is None:
            self.planner.reset()
        else:
            self.planner.seed(seed)
        self.last_info = None

    def act(self, obs) -> np.ndarray:
        """The first action of the best plan from ``obs`` (receding horizon)."""
        action, self.last_info = self.planner.plan(obs)
        return action


class RandomAgent:
    """Uniform random actions in the action box: the data of iteration 1 (Algorithm 3)."""

    def __init__(self, action_space, seed: int = 0):
        self.low = np.asarray(action_space.low, dtype=np.float64)
        self.high = np.asarray(action_space.high, dtype=np.float64)
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, obs) -> np.ndarray:
        return self.rng.uniform(self.low, self.high)


class ActionRepeat(PassThrough):
    """Hold each action for ``k`` env steps; rewards and costs add up over the k steps.

    The wrapped env keeps the 6-tuple step. ``info["goal_met"]`` becomes the number of
    goals met during the k steps (0 is falsy, so ``if info["goal_met"]`` still works) and
    ``info["env_steps"]`` the number of env steps actually taken (fewer if the episode
    ended inside the block). Other attributes pass through to the inner env.
    """

    def __init__(self, env, k: int):
        self.env = env
        self.k = check_int("action_repeat", k)
        self.observation_space = env.observation_space
        self.action_space = env.action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        reward = cost = 0.0
        goals = steps = 0
        terminated = truncated = False
        info: dict = {}
        for _ in range(self.k):
            obs, r, c, terminated, truncated, info = self.env.step(action)
            reward, cost, steps = reward + float(r), cost + float(c), steps + 1
            goals += int(bool(info.get("goal_met", False)))
            if terminated or truncated:
                break
        info = {**info, "goal_met": goals, "env_steps": steps}
        return obs, reward, cost, terminated, truncated, info


@dataclass
class Episode:
    """One episode: its (macro-step) transitions and the numbers progress.csv logs."""

    states: np.ndarray        # [T, S]
    actions: np.ndarray       # [T, A]
    next_states: np.ndarray   # [T, S]
    rewards: np.ndarray       # [T]
    costs: np.ndarray         # [T]
    dones: np.ndarray         # [T]
    ep_return: float          # J_r, the undiscounted sum of rewards
    ep_cost: float            # J_c, the sum of costs
    goals: int                # goals met
    env_steps: int            # env steps taken (T * action repeat, or fewer at the end)
    plan_s: float             # seconds spent choosing actions
    env_s: float              # seconds spent inside env.step (physics and sensors)
    wall_s: float             # seconds for the whole episode

    @property
    def decisions(self) -> int:
        return len(self.rewards)

    @property
    def plan_ms(self) -> float:
        """Mean milliseconds per decision."""
        return 1000.0 * self.plan_s / max(self.decisions, 1)


def run_episode(env, agent, *, seed: int, max_steps: int | None = None,
                progress: bool = False, desc: str = "episode") -> Episode:
    """Run one episode of ``agent`` in a 6-tuple CMDP env and record it (Algorithm 4, 4-10).

    ``max_steps`` caps the env steps (the env's own time limit applies too). With an
    `ActionRepeat` env the cap is met to within one block.
    """
    from tqdm.auto import tqdm

    start = time.perf_counter()
    obs, _ = env.reset(seed=seed)
    agent.reset(seed=seed)
    k = getattr(env, "k", 1) if isinstance(env, ActionRepeat) else 1
    limit = None if max_steps is None else check_int("max_steps", max_steps)
    known = limit if limit is not None else getattr(env, "max_episode_steps", None)
    bar_total = math.ceil(known / k) if isinstance(known, int) else None
    rows: dict[str, list] = {key: [] for key in ("s", "a", "s1", "r", "c", "d")}
    plan_s = env_s = 0.0
    goals = steps = 0
    with tqdm(total=bar_total, desc=desc, disable=not progress, leave=False) as bar:
        while True:
            t0 = time.perf_counter()
            action = np.asarray(agent.act(obs), dtype=np.float64)
            t1 = time.perf_counter()
            next_obs, reward, cost, terminated, truncated, info = env.step(action)
            t2 = time.perf_counter()
            plan_s, env_s = plan_s + (t1 - t0), env_s + (t2 - t1)
            steps += int(info.get("env_steps", 1))
            goals += int(info.get("goal_met", 0) or 0)
            capped = limit is not None and steps >= limit
            done = bool(terminated or truncated or capped)
            for key, value in zip(rows, (obs, action, next_obs, reward, cost, done), strict=True):
                rows[key].append(value)
            bar.update(1)
            if done:
                break
            obs = next_obs
    rewards = np.asarray(rows["r"], dtype=np.float64)
    costs = np.asarray(rows["c"], dtype=np.float64)
    return Episode(
        states=np.asarray(rows["s"], np.float32), actions=np.asarray(rows["a"], np.float32),
        next_states=np.asarray(rows["s1"], np.float32), rewards=rewards.astype(np.float32),
        costs=costs.astype(np.float32), dones=np.asarray(rows["d"], bool),
        ep_return=float(rewards.sum()), ep_cost=float(costs.sum()), goals=goals,
        env_steps=steps, plan_s=plan_s, env_s=env_s, wall_s=time.perf_counter() - start)
