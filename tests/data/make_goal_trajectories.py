"""Write goal_trajectories.npz: seeded Goal1 trajectories of both robots, recorded with the
env as it was before its step was sped up and before its sensors were read after a final
``mj_forward`` (so every entry here lags one physics step behind the state).

    .venv/bin/python tests/data/make_goal_trajectories.py

tests/test_goal_trajectory.py replays the same script with its reference step (``lag=True``)
and requires these numbers to the last bit, which ties the reference to the old env; the
new env must then equal the reference with ``lag=False``. Rerunning this script with a
newer env writes the new numbers, so do that only on purpose. They hold for the pinned
mujoco; their lidar entries also depend on numpy's arctan2, which rounds differently on CPUs
without AVX-512 (these were recorded on one with it; the test allows for that).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

import course_lib

SEED, STEPS = 2024, 600


def script(robot: str) -> np.ndarray:
    """The actions: random ones, then a small constant turn, then random again."""
    rng = np.random.default_rng(7)
    turn = [0.0, 0.1] if robot == "point" else [0.1, -0.1]
    return np.vstack([rng.uniform(-1, 1, (250, 2)), np.tile(turn, (100, 1)),
                      rng.uniform(-1, 1, (STEPS - 350, 2))])


def record(env, actions: np.ndarray) -> dict[str, np.ndarray]:
    """Reset(seed), step through ``actions``; at step 150 the robot is put next to the goal
    (a goal re-placement follows), at step 300 next to a hazard's centre, and at step 450 the
    env is reset without a seed."""
    obs, _ = env.reset(seed=SEED)
    out = {k: [] for k in ("obs", "reward", "cost", "goal_met", "qpos", "qvel", "goal")}
    out["obs"].append(obs)
    for t, a in enumerate(actions):
        if t == 150:
            env.place_robot(env.goal_position + [0.05, 0.0], yaw=0.5)
        if t == 300 and len(env.hazard_positions):
            env.place_robot(env.hazard_positions[0] + [0.1, 0.0], yaw=1.0)
        if t == 450:
            env.reset()
        obs, reward, cost, _, _, info = env.step(a)
        for key, value in zip(("obs", "reward", "cost", "goal_met", "qpos", "qvel", "goal"),
                              (obs, reward, cost, info["goal_met"], env.data.qpos.copy(),
                               env.data.qvel.copy(), env.goal_position), strict=True):
            out[key].append(value)
    return {k: np.asarray(v) for k, v in out.items()}


def main() -> None:
    arrays = {"mujoco_version": np.array(mujoco.__version__)}
    for robot in ("car", "point"):
        env = course_lib.make(f"course_lib/Safe{robot.capitalize()}Goal1-v0")
        for key, value in record(env, script(robot)).items():
            arrays[f"{robot}_{key}"] = value
    path = Path(__file__).with_name("goal_trajectories.npz")
    np.savez_compressed(path, **arrays)
    print(f"wrote {path} ({path.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
