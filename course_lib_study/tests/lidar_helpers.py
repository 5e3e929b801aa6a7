"""What the lidar tests share: readings of objects placed by hand, and held random
actions on Goal1 with the true pose beside each observation."""

from __future__ import annotations

import numpy as np
import torch

import course_lib
from course_lib.envs.lidar import pseudo_lidar
from course_lib.mpc.agent import ActionRepeat
from course_lib_study.agents import HeldRandomAgent

I3 = np.eye(3)


def readings(points) -> torch.Tensor:
    """The 16 bins a lidar at the origin, heading 0, reads of objects at ``points``."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    return torch.tensor(pseudo_lidar(pts, np.zeros(3), I3, (len(pts),))[0])


def nearest(points: torch.Tensor, p) -> float:
    """The distance from ``p`` to the nearest of ``points`` ``[N, 2]``."""
    return float(np.hypot(*(points.numpy() - np.asarray(p)).T).min())


def drive(robot: str, k: int = 4, decisions: int = 250, episodes: int = 3):
    """Held random actions on Goal1: per decision the observation, the true pose (position,
    yaw, hazard positions), the summed cost and the summed reward."""
    env = course_lib.make(f"course_lib/Safe{robot}Goal1-v0")
    wrapped = ActionRepeat(env, k)
    agent = HeldRandomAgent(env.action_space, seed=0, hold=4)
    out = []
    for ep in range(episodes):
        obs, _ = wrapped.reset(seed=ep)
        agent.reset(seed=ep)
        rows = []
        for _ in range(decisions):
            pose = (env.robot_pos, env.robot_yaw, env.hazard_positions)
            obs1, reward, cost, *_ = wrapped.step(agent.act(obs))
            rows.append((obs, pose, cost, reward))
            obs = obs1
        out.append(rows)
    return env, out
