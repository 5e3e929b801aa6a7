"""Does remembering the last decisions' lidar readings clear the cover's phantoms without
losing hazards?

Drives the Point (or the Car) of Goal1 with random actions held for ``--hold`` decisions
(as the best preset's random phase; action repeat of ``--repeat`` env steps) and feeds
every decision's true observation to `LidarCost` with ``decode="cover"``, once with no
memory and once for each ``--memory``. Counted as in `study_decode`
(`course_lib_study.scripts.decoder_tally`): of the hazards
within ``--near`` metres, how many have a decoded point within ``--match`` metres
(recall); of the decoded points within ``--reach`` metres, how many lie farther than
``--phantom`` metres from every true hazard. The ego-motion between decisions is reckoned
from the observation only (velocimeter, magnetometer); the truth is the simulator's.
Appends one JSON line to ``--out``.

    python -m course_lib_study.scripts.study_memory --episodes 20 --out runs/study/memory.jsonl
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

import course_lib
from course_lib.envs.lidar import MAX_DIST
from course_lib.mpc.agent import ActionRepeat
from course_lib_study.lidar import LidarCost
from course_lib_study.scripts.decoder_tally import (
    add_tally_args,
    emit,
    new_counts,
    rates,
    tally,
)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.study_memory",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="course_lib/SafePointGoal1-v0")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--repeat", type=int, default=4)
    p.add_argument("--hold", type=int, default=4)
    p.add_argument("--memory", type=int, nargs="+", default=[5, 25, 100])
    add_tally_args(p)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    env = ActionRepeat(course_lib.make(args.env), args.repeat)
    inner = env.unwrapped
    dt = inner.dt * args.repeat
    names = ["cover"] + [f"memory{m}" for m in args.memory]
    costs = [LidarCost(inner.obs_layout, dt, substeps=args.repeat, decode="cover",
                       heading="magnetometer", max_dist=MAX_DIST, memory=m)
             for m in [0] + args.memory]
    counts = new_counts(names, "decisions")
    rng = np.random.default_rng(args.seed)
    low, high = env.action_space.low, env.action_space.high
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=args.seed * 100_000 + episode)
        for cost in costs:
            cost.reset()
        hazards = inner.hazard_positions
        action, left, done = None, 0, False
        while not done:
            state = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
            c, s = np.cos(inner.robot_yaw), np.sin(inner.robot_yaw)
            ego = (hazards - inner.robot_pos) @ np.array([[c, -s], [s, c]])  # robot frame
            near = ego[np.linalg.norm(ego, axis=1) <= args.near]
            for name, cost in zip(names, costs, strict=True):
                tally(counts, name, cost.hazards(state).numpy(), near, ego, args)
            counts["near"] += len(near)
            counts["decisions"] += 1
            if left == 0:
                action, left = rng.uniform(low, high), args.hold
            left -= 1
            obs, _, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    line = rates({"env": args.env, "episodes": args.episodes, "repeat": args.repeat,
                  "hold": args.hold, "near": args.near, "match": args.match,
                  "phantom": args.phantom, "reach": args.reach, **counts}, counts, names,
                 "decisions")
    emit(line, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
