"""Lesson helpers for the learning loop on the car (thesis 3.3-3.5): runs and models made
once and kept, so that a widget over H and K only replans.

* `cached_run`: a learning-loop run in a folder named after its settings; run again with
  the same settings it is read back from disk instead of trained again.
* `ModelCache`: one model per (data, learning rate, seed), kept in memory and on disk.
* `drive`: one MPC episode with given H and K over a model, with the robot's path.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from course_lib.validation import check_int, check_number


def settings_key(*parts) -> str:
    """A short stable name for some settings or data (hex digest of their bytes / JSON)."""
    h = hashlib.sha1()
    for part in parts:
        h.update(part.tobytes() if isinstance(part, np.ndarray) else
                 json.dumps(part, sort_keys=True, default=str).encode())
    return h.hexdigest()[:10]


def cached_run(config, root, name: str = "run"):
    """`train` ``config`` into ``root/<name>-<key of its settings>``, or read the run back
    when that folder already holds it (a finished run is not trained again; an interrupted
    one is resumed). Returns the `RunResult`."""
    from course_lib.mpc.loop import RunResult, train
    from course_lib.mpc.runfolder import read_progress

    settings = {k: v for k, v in config.to_dict().items() if k not in ("progress", "verbose")}
    folder = Path(root) / f"{name}-{settings_key(settings)}"
    if (folder / "summary.json").exists():  # written last: the run is complete
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        return RunResult(folder, read_progress(folder), summary)
    if (folder / "config.json").exists():
        return train(out=folder, resume=True, progress=config.progress, verbose=config.verbose)
    return train(config, out=folder)


class ModelCache:
    """Models of one data set, trained once per (learning rate, seed): in memory, and as
    checkpoints in ``folder`` (so a restarted kernel finds them too). ``model_config`` is
    a `ModelConfig` whose lr and seed each `get` replaces."""

    def __init__(self, data, state_dim: int, action_dim: int, model_config, folder):
        from course_lib.models.training import as_transitions

        t = as_transitions(data)
        self.data, self.dims, self.config = data, (state_dim, action_dim), model_config
        self.folder = Path(folder)
        self.data_key = settings_key(t.states, t.actions, t.next_states, t.rewards, t.costs)
        self.models: dict = {}
        self.trained = 0  # fits made by this cache (not read back)

    def path(self, lr: float, seed: int) -> Path:
        cfg = self.config.replace(lr=float(lr), seed=int(seed))
        key = settings_key(self.data_key, cfg.__dict__)
        return self.folder / f"model-lr{lr:.0e}-seed{seed}-{key}.pt"

    def get(self, lr: float, seed: int = 0, progress: bool = True):
        """(model, curve dict, where it came from: "memory", "disk" or "trained")."""
        from course_lib.models import DynamicsModel

        check_number("lr", lr, 0, open_low=True)
        check_int("seed", seed, 0)
        path = self.path(lr, seed)
        if path in self.models:
            return (*self.models[path], "memory")
        curve_file = path.with_suffix(".json")
        if path.exists() and curve_file.exists():
            model = DynamicsModel.load(path, device=self.config.device)
            self.models[path] = (model, json.loads(curve_file.read_text(encoding="utf-8")))
            return (*self.models[path], "disk")
        model = DynamicsModel(*self.dims, self.config.replace(lr=float(lr), seed=int(seed)))
        curve = model.fit(self.data, progress=progress).to_dict()
        self.folder.mkdir(parents=True, exist_ok=True)
        model.save(path)
        curve_file.write_text(json.dumps(curve), encoding="utf-8")
        self.models[path] = (model, curve)
        self.trained += 1
        return model, curve, "trained"


@dataclass
class Drive:
    """One episode driven by MPC: robot positions ``[T+1, 2]``, rewards and costs ``[T]``."""

    path: np.ndarray
    rewards: np.ndarray
    costs: np.ndarray
    goals: int
    plan_ms: float
    layout: object  # a Figure with the start's top view (hazards, goal, robot)


def drive(env, model, horizon: int, samples: int, steps: int, seed: int = 0,
          planner: str = "rs", **plan) -> Drive:
    """Drive ``steps`` env steps with receding-horizon MPC (``planner`` over ``model``
    with H = ``horizon``, K = ``samples``, the fast preset's other settings) from
    ``env.reset(seed=seed)``."""
    from course_lib import lessons
    from course_lib.mpc import make_config

    check_int("steps", steps, 1)
    agent = make_config("fast", mode="interactive", horizon=horizon, samples=samples,
                        planner=planner, seed=seed, **plan).make_agent(model, env)
    obs, _ = env.reset(seed=seed)
    agent.reset(seed=seed)
    fig, ax = lessons.figure(1, 2, width=4.6, height=4.3)
    lessons.plot_goal_layout(env, ax=ax[0])
    path, rewards, costs, goals, plan_s = [np.asarray(env.robot_pos)[:2]], [], [], 0, 0.0
    for _ in range(steps):
        start = time.perf_counter()
        action = agent.act(obs)
        plan_s += time.perf_counter() - start
        obs, r, c, terminated, truncated, info = env.step(action)
        path.append(np.asarray(env.robot_pos)[:2])
        rewards.append(r)
        costs.append(c)
        goals += int(info.get("goal_met", 0))
        if terminated or truncated:
            break
    return Drive(np.array(path), np.array(rewards), np.array(costs), goals,
                 1000 * plan_s / max(len(rewards), 1), fig)


def plot_drive(d: Drive, title: str = ""):
    """The path over the start's top view (red where a step had cost) and the running
    return and cost; returns the figure."""
    ax, curves = d.layout.axes[0], d.layout.axes[1]
    ax.plot(d.path[:, 0], d.path[:, 1], color="black", lw=1.5, label="driven path")
    hit = np.flatnonzero(d.costs > 0) + 1
    ax.plot(d.path[hit, 0], d.path[hit, 1], ".", color="tab:red", ms=4)
    ax.set_title(title, fontsize=9)
    curves.plot(np.cumsum(d.rewards), label="return so far")
    curves.plot(np.cumsum(d.costs), color="tab:red", label="cost so far")
    curves.set_xlabel("env step")
    curves.legend(fontsize=8)
    curves.set_title(f"return {d.rewards.sum():.2f}, cost {d.costs.sum():.0f}, goals "
                     f"{d.goals}; {d.plan_ms:.1f} ms per decision", fontsize=9)
    return d.layout


__all__ = ["Drive", "ModelCache", "cached_run", "drive", "plot_drive", "settings_key"]
