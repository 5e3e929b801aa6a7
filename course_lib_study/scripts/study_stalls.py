"""Where does the return go when the planner respects the hazards?

For each run's MPC episodes of one iteration (the episodes that store their transitions),
the share of decisions spent close to a hazard (nearest hazard reading above
``--near``: 0.85 is 0.45 m from the hazard's centre, 0.25 m from its edge, with the 3 m
lidar), the mean planar speed, and the return and cost, for the low-return episodes
(return below ``--low``) and the others. Appends one JSON line per run to ``--out``; the
study page's "stalls" table (docs/results.md) is made of them.

    python -m course_lib_study.scripts.study_stalls runs/study/car_near_g_hold4_s0 \\
        runs/study/car_heads_s0 --iteration 3 --out runs/study/stalls.jsonl
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import course_lib
from course_lib_study.scripts.shared import open_run


def goal_angle(goal_lidar: np.ndarray) -> np.ndarray:
    """The goal's bearing in degrees, 0 straight ahead, +-180 behind, from the brightest
    goal-lidar bin (bin i spans i to i+1 sixteenths of a turn, counter-clockwise from the
    robot's forward axis, `course_lib.envs.lidar`)."""
    n = goal_lidar.shape[1]
    centre = (np.argmax(goal_lidar, axis=1) + 0.5) * 360.0 / n
    return (centre + 180.0) % 360.0 - 180.0


def episode_stats(states: np.ndarray, rewards: np.ndarray, costs: np.ndarray, lidar: slice,
                  speed: slice, near: float, goal: slice | None = None) -> dict:
    reading = states[:, lidar].max(1)  # the nearest hazard's reading, appended or not
    out = {"return": float(rewards.sum()), "cost": float(costs.sum()),
           "share_near": float((reading > near).mean()),
           "speed": float(np.linalg.norm(states[:, speed], axis=1).mean())}
    if goal is not None:  # the goal behind the car (more than 90 degrees off its heading)
        out["share_away"] = float((np.abs(goal_angle(states[:, goal])) > 90.0).mean())
    return out


def summarise(episodes: list[dict], low: float) -> dict:
    out = {}
    for name, group in (("low_return", [e for e in episodes if e["return"] < low]),
                        ("others", [e for e in episodes if e["return"] >= low])):
        out[name] = {"episodes": len(group), **{k: float(np.mean([e[k] for e in group]))
                                                 if group else None
                                                 for k in ("return", "cost", "share_near",
                                                           "speed", "share_away")
                                                 if all(k in e for e in episodes)}}
    r = np.array([e["return"] for e in episodes])
    s = np.array([e["share_near"] for e in episodes])
    out["corr_return_share_near"] = (float(np.corrcoef(r, s)[0, 1])
                                     if len(r) > 2 and r.std() > 0 and s.std() > 0 else None)
    if all("share_away" in e for e in episodes):
        a = np.array([e["share_away"] for e in episodes])
        out["corr_return_share_away"] = (float(np.corrcoef(r, a)[0, 1])
                                         if len(r) > 2 and r.std() > 0 and a.std() > 0
                                         else None)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.study_stalls",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+")
    p.add_argument("--iteration", type=int, required=True,
                   help="the MPC episodes collected in this iteration (by the model before)")
    p.add_argument("--near", type=float, default=0.85)
    p.add_argument("--low", type=float, default=10.0)
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    lines = []
    for run in args.runs:
        folder, cfg = open_run(run)
        env = course_lib.make(cfg.env_id)
        lidar, vel = env.obs_layout["hazards_lidar"], env.obs_layout["velocimeter"]
        goal = env.obs_layout["goal_lidar"]
        n = folder.count(args.iteration, "mpc")
        if n == 0:
            raise ValueError(f"--iteration: {run} has no MPC episodes in iteration "
                             f"{args.iteration}")
        episodes = []
        for i in range(n):
            ep = folder.load_episode(args.iteration, "mpc", i)[1]
            episodes.append(episode_stats(ep["states"], ep["rewards"], ep["costs"], lidar,
                                          slice(vel.start, vel.start + 2), args.near,
                                          goal))
        line = {"run": Path(run).name, "iteration": args.iteration, "near": args.near,
                "low": args.low, **summarise(episodes, args.low)}
        lines.append(line)
        print(json.dumps(line))
    with open(args.out, "a") as fh:
        fh.writelines(json.dumps(line) + "\n" for line in lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
