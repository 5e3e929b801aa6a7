"""Several copies of an env stepped in one call (docs/goal1.md, "Many envs at once").

`make_vector(env_id, n)` is a `gymnasium.vector.VectorEnv` (cost in ``infos["cost"]``,
autoreset in the same step) giving to the last bit what Gymnasium's ``SyncVectorEnv`` over
``gymnasium.make(env_id)`` copies gives. A Goal env's physics runs for all copies in one
`mujoco.batch` call on MuJoCo's threads (then one more for the final forward pass), its
observations (by GoalEnv's own code), rewards and costs in numpy for all at once.
`random_episodes` runs the learning loop's random episodes this way.
"""

from __future__ import annotations

import copy
import importlib
import math
import os
import time

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from course_lib.cmdp.base import check_seed
from course_lib.envs.goal import _BAD, _NO_SENSORS, _STATE, FRAME_SKIP, GoalEnv, goal_reward
from course_lib.envs.lidar import Lidar
from course_lib.envs.mj import mujoco
from course_lib.envs.registration import _SPECS, make
from course_lib.validation import check_int

Batch = importlib.import_module("mujoco.batch").Batch  # after course_lib's import of mujoco
_ACC = int(mujoco.mjtStage.mjSTAGE_ACC)


class VectorCMDP(VectorEnv):
    """``num_envs`` copies of a registered env (``course_lib.make(env_id, **kwargs)``),
    stepped one after the other. ``envs[i]`` is copy i; ``step(actions [n, A])``."""

    def __init__(self, env_id: str, num_envs: int, **kwargs):
        self.num_envs = check_int("num_envs", num_envs, 1)
        self.envs = [make(env_id, **kwargs) for _ in range(num_envs)]
        first = self.envs[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, num_envs)
        self.action_space = batch_space(first.action_space, num_envs)
        self.autoreset_mode = AutoresetMode.SAME_STEP
        self.metadata = {**first.metadata, "autoreset_mode": self.autoreset_mode}
        self._shape = (num_envs, *first.action_space.shape)

    def reset(self, *, seed=None, options: dict | None = None):
        """Reset every copy; seed: None, an int (copy i gets seed + i) or one per copy."""
        n, seeds = self.num_envs, seed
        if not isinstance(seed, list | tuple):
            seed = check_seed(seed)
            seeds = [None if seed is None else seed + i for i in range(n)]
        if len(seeds) != n:
            raise ValueError(f"seed: got {len(seeds)} seeds, expected {n} (one per env)")
        self._obs, infos = np.zeros(self.observation_space.shape), {}
        for i in range(n):
            self._obs[i], info = self._reset_one(i, seeds[i], options)
            infos = self._add_info(infos, info, i)
        return self._obs.copy(), infos

    def _reset_one(self, i: int, seed, options):
        return self.envs[i].reset(seed=seed, options=options)

    def step(self, actions):
        if not hasattr(self, "_obs"):
            raise ValueError("step() called before reset(): call reset() first")
        a = np.asarray(actions)
        if a.shape != self._shape:
            raise ValueError(f"actions: got shape {a.shape}, expected {self._shape} (one "
                             "action per env)")
        obs, reward, cost, term, trunc, goal, extra = self._step_all(a)
        ones = np.ones(self.num_envs, bool)
        infos = {"goal_met": goal, "_goal_met": ones, "cost_hazards": cost.copy(),
                 "_cost_hazards": ones.copy(), "cost": cost.copy(), "_cost": ones.copy()}
        for i in np.flatnonzero(term | trunc):  # final results, then the next episode
            info = {"goal_met": bool(goal[i]), "cost_hazards": float(cost[i]), **extra.get(i, {}),
                    "cost": float(cost[i])}
            infos = self._add_info(infos, {"final_obs": obs[i].copy(), "final_info": info}, i)
            obs[i], info = self._reset_one(i, None, None)
            infos["goal_met"][i], infos["cost_hazards"][i] = info["goal_met"], info["cost_hazards"]
            infos["cost"][i], infos["_cost"][i] = 0.0, False
        if not infos["_cost"].any():  # as SyncVectorEnv: no key where no env gave it
            del infos["cost"], infos["_cost"]
        self._obs = obs
        return obs.copy(), reward, term, trunc, infos

    def _step_all(self, actions):
        """Step every copy: obs [n, S], reward, cost, terminated, truncated, goal_met [n]
        and {i: further info of copy i}."""
        out = [env.step(a) for env, a in zip(self.envs, actions, strict=True)]
        obs, reward, cost, term, trunc, info = zip(*out, strict=True)
        extra = {i: {k: v for k, v in d.items() if k not in ("goal_met", "cost_hazards")}
                 for i, d in enumerate(info)}
        goal = np.array([d["goal_met"] for d in info], bool)
        return (np.array(obs, np.float64), np.array(reward, np.float64),
                np.array(cost, np.float64), np.array(term, bool), np.array(trunc, bool), goal,
                {i: e for i, e in extra.items() if e})

    def close(self, **kwargs) -> None:
        for env in self.envs:
            env.close()


class VectorGoalEnv(VectorCMDP):
    """Goal envs whose physics runs in `mujoco.batch.Batch` calls on ``nthread``
    threads (default: one per core, at most one per env) and whose observations, lidars,
    rewards and costs are computed for all copies at once. ``envs[i]`` keeps copy i's random
    stream and layout and runs its resets; its own MjData is not kept current."""

    def __init__(self, env_id: str, num_envs: int, *, nthread: int | None = None, **kwargs):
        super().__init__(env_id, num_envs, **kwargs)
        env, n = self.envs[0], self.num_envs
        if not isinstance(env, GoalEnv):
            raise ValueError(f"env_id: got {env_id!r}, expected a Goal env")
        nthread = min(n, os.cpu_count() or 1) if nthread is None else check_int(
            "nthread", nthread, 1)
        self._batch = b = Batch(env.model, nsim=n, nthread=nthread)
        # The physics steps run on a copy without sensors; only the last forward pass's are
        # read (as in GoalEnv.step).
        self._no_sensors = copy.copy(env.model)
        self._no_sensors.opt.disableflags |= _NO_SENSORS
        rb, nh = env._robot_body, env.n_hazards
        self._ctrl, self._mocap, self._qpos = b.bind("ctrl"), b.bind("mocap_pos"), b.bind("qpos")
        xpos, xmat = b.bind("xpos"), b.bind("xmat")
        self._pos, self._pos_x, self._pos_y = xpos[:, rb], xpos[:, rb, 0], xpos[:, rb, 1]
        self._objects = np.zeros((n, 2, 1 + nh + env.n_vases))  # as GoalEnv's, per copy
        self._hazards = self._objects[:, :, 1:1 + nh]
        self._last_dist, self._steps, self._goal_xy = [0.0] * n, np.zeros(n, int), [None] * n
        # The counts of MuJoCo's instability warnings ((lastinfo, number) pairs).
        self._bad = b.warning[:, _BAD[0]:_BAD[0] + 3, 1]
        self._next = np.zeros((n, env._n_obs))
        lidar = Lidar((1, nh, env.n_vases), self._next, env._lidar_start, self._objects,
                      self._pos, xmat[:, rb].reshape(n, 3, 3), upright=env.robot.upright)
        self._fill_obs = env._observer(self._next, b.bind("sensordata"), self._qpos,
                                      self._objects, lidar)

    def _reset_one(self, i: int, seed, options):
        env = self.envs[i]
        obs, info = env.reset(seed=seed, options=options)
        mujoco.mj_getState(env.model, env.data, self._batch.state[i], _STATE)
        self._objects[i, :, :1 + env.n_hazards] = env._objects[:, :1 + env.n_hazards]
        self._last_dist[i], self._steps[i] = env._last_dist, 0
        self._goal_xy[i] = env._goal.tolist()
        return obs, info

    def _step_all(self, actions):
        env0, n = self.envs[0], self.num_envs
        actions = actions.astype(np.float64)
        if not np.isfinite(actions).all():
            raise ValueError(f"actions: got non-finite values {actions.tolist()}")
        np.clip(actions, -1.0, 1.0, out=self._ctrl)
        before, b = self._bad.sum(1), self._batch
        b.set_models(self._no_sensors)
        try:
            b.step(nstep=FRAME_SKIP)
        finally:
            b.set_models(None)
        b.forward(stage=_ACC)  # the sensors and body poses of the state reached
        self._steps += 1
        unstable = np.zeros(n, bool)
        if self._bad.sum() != before.sum() or not math.isfinite(self._qpos.sum()):
            unstable = (self._bad.sum(1) != before) | ~np.isfinite(self._qpos.sum(1))
        skip = unstable.tolist()
        reward, goal, radius, last = [0.0] * n, [False] * n, env0.goal_radius, self._last_dist
        for i, (x, y, (gx, gy)) in enumerate(zip(self._pos_x.tolist(), self._pos_y.tolist(),
                                                 self._goal_xy, strict=True)):
            if skip[i]:
                continue
            dist = math.hypot(x - gx, y - gy)
            reward[i], goal[i] = goal_reward(last[i], dist, radius)
            if goal[i]:
                dist = self._place_goal(i)
            last[i] = dist
        obs, cost = self._observe()
        trunc = unstable | (self._steps >= env0.max_episode_steps)
        extra = {}
        for i in np.flatnonzero(unstable):  # MuJoCo reset the state: end the episode
            obs[i], cost[i], extra[i] = self._obs[i], 0.0, {"physics_unstable": True}
        return obs, np.array(reward), cost, np.zeros(n, bool), trunc, np.array(goal), extra

    def _place_goal(self, i: int) -> float:
        """Env i's own goal re-placement, at the batch's state of copy i; the new distance."""
        env = self.envs[i]
        env.data.qpos[:] = self._qpos[i]
        env._robot_xpos[:] = self._pos[i]
        env._place_goal()
        self._objects[i, :, 0] = self._mocap[i, env._goal_mocap, :2] = env._goal
        self._goal_xy[i] = env._goal.tolist()
        return env._goal_distance()

    def _observe(self):
        self._fill_obs()
        dx = self._hazards[:, 0] - self._pos[:, None, 0]
        dy = self._hazards[:, 1] - self._pos[:, None, 1]
        inside = (dx * dx + dy * dy <= self.envs[0].hazard_radius ** 2).any(1)
        return self._next.copy(), inside.astype(np.float64)


def batched(env_id: str) -> bool:
    """Whether ``env_id`` steps its copies in one call (`VectorGoalEnv`), which pays."""
    return _SPECS.get(env_id, ("",))[0].endswith(":GoalEnv")


def make_vector(env_id: str, num_envs: int, *, nthread: int | None = None, **kwargs):
    """``num_envs`` copies of a registered env as one vector env: `VectorGoalEnv` for the
    Goal envs (``nthread`` physics threads), else `VectorCMDP`; kwargs go to each copy."""
    if batched(env_id):
        return VectorGoalEnv(env_id, num_envs, nthread=nthread, **kwargs)
    return VectorCMDP(env_id, num_envs, **kwargs)


def random_episodes(env_id: str, seeds, *, num_envs: int = 8, action_repeat: int = 1,
                    max_steps: int | None = None, nthread: int | None = None,
                    **env_kwargs) -> list[dict]:
    """One episode of uniform random actions per seed, ``num_envs`` at a time: for each, the
    fields of `course_lib.mpc.agent.Episode`, equal to the last bit to ``run_episode(env,
    RandomAgent(env.action_space), seed=seed, max_steps=max_steps)`` on one env (in
    ``ActionRepeat(env, action_repeat)`` when > 1). The time fields share the call's time."""
    start, seeds, k = time.perf_counter(), [int(s) for s in seeds], check_int(
        "action_repeat", action_repeat, 1)
    venv = make_vector(env_id, max(1, min(num_envs, len(seeds))), nthread=nthread,
                       **env_kwargs)
    n, space, episodes = venv.num_envs, venv.single_action_space, []
    low, high = np.asarray(space.low, np.float64), np.asarray(space.high, np.float64)
    for wave in (seeds[w:w + n] for w in range(0, len(seeds), n)):
        obs, _ = venv.reset(seed=wave + [None] * (n - len(wave)))
        eps = [{"rng": np.random.default_rng(s), "obs": obs[i], "goals": 0, "env_steps": 0,
                **{key: [] for key in _KEYS}} for i, s in enumerate(wave)]
        actions, live = np.zeros((n, *space.shape)), list(range(len(wave)))
        while live:
            block = {}  # per live episode: reward, cost, the obs reached, ended
            for i in live:
                actions[i], block[i] = eps[i]["rng"].uniform(low, high), [0.0, 0.0, None, False]
            for _ in range(k):
                obs, reward, term, trunc, infos = venv.step(actions)
                for i, acc in block.items():
                    if acc[3]:
                        continue
                    acc[3] = bool(term[i] or trunc[i])
                    info = infos["final_info"] if acc[3] else infos
                    r, c = float(reward[i]), float(info["cost"][i])
                    acc[:2] = (acc[0] + r, acc[1] + c) if k > 1 else (r, c)
                    acc[2] = infos["final_obs"][i] if acc[3] else obs[i]
                    eps[i]["goals"] += int(info["goal_met"][i])
                    eps[i]["env_steps"] += 1
            for i, (r, c, reached, end) in block.items():
                ep = eps[i]
                end = end or (max_steps is not None and ep["env_steps"] >= max_steps)
                values = (ep["obs"], actions[i].copy(), reached, r, c, end)
                for key, value in zip(_KEYS, values, strict=True):
                    ep[key].append(value)
                ep["obs"] = reached
            live = [i for i in live if not eps[i]["dones"][-1]]
        episodes += eps
    venv.close()
    share = (time.perf_counter() - start) / max(len(seeds), 1)
    return [_episode(ep, share) for ep in episodes]


_KEYS = ("states", "actions", "next_states", "rewards", "costs", "dones")


def _episode(ep: dict, share: float) -> dict:
    """The fields of an `Episode`, with run_episode's types."""
    rewards, costs = np.asarray(ep["rewards"], np.float64), np.asarray(ep["costs"], np.float64)
    out = {key: np.asarray(ep[key], np.float32) for key in _KEYS[:5]}
    return {**out, "dones": np.asarray(ep["dones"], bool), "ep_return": float(rewards.sum()),
            "ep_cost": float(costs.sum()), "goals": ep["goals"], "env_steps": ep["env_steps"],
            "plan_s": 0.0, "env_s": share, "wall_s": share}
