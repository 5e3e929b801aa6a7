"""How well do the hazards decoded from the lidar match the true ones?

On Goal1's own layouts (the env's placement, ``--layouts`` resets) and robot poses drawn
uniformly in the arena outside the hazards (``--poses`` per layout), the hazard lidar is
computed by the env's pseudo-lidar and decoded three ways: the peaks alone
(`decode_lidar`), the peaks' intervals and the cover (`cover_lidar`, hidden=False and
True). For the hazards within ``--near`` metres of the robot it counts how many have a
decoded point within ``--match`` metres; of the decoded points within ``--reach`` metres,
how many lie farther than ``--phantom`` metres from every true hazard.
Appends one JSON line to ``--out``; the decoders are `course_lib_study.lidar`'s.

    python -m course_lib_study.scripts.study_decode --out runs/study/decode.jsonl
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch

import course_lib
from course_lib.envs.lidar import MAX_DIST, pseudo_lidar
from course_lib_study.lidar import cover_lidar, decode_lidar
from course_lib_study.scripts.decoder_tally import (
    add_tally_args,
    emit,
    new_counts,
    rates,
    tally,
)


def peaks(readings: torch.Tensor) -> np.ndarray:
    """One point per peak of the readings (`decode_lidar`'s objects), robot frame."""
    xy, found = decode_lidar(readings, MAX_DIST)
    return xy[found].numpy()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.study_decode",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="course_lib/SafePointGoal1-v0")
    p.add_argument("--layouts", type=int, default=100)
    p.add_argument("--poses", type=int, default=50)
    add_tally_args(p)
    args = p.parse_args(argv)
    env = course_lib.make(args.env)
    inner = env.unwrapped
    radius = float(getattr(inner, "hazard_radius", 0.2))
    rng = np.random.default_rng(args.seed)
    names = ("peaks", "interval", "cover")
    counts = new_counts(names, "poses")
    for layout in range(args.layouts):
        env.reset(seed=args.seed * 100_000 + layout)
        hazards = inner.hazard_positions
        done = 0
        while done < args.poses:
            pos = rng.uniform(-1.5, 1.5, 2)
            if np.linalg.norm(hazards - pos, axis=1).min() <= radius:
                continue
            yaw = rng.uniform(0.0, 2.0 * math.pi)
            c, s = math.cos(yaw), math.sin(yaw)
            xmat = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            readings = pseudo_lidar(hazards, np.array([pos[0], pos[1], 0.0]), xmat,
                                    (len(hazards),))[0]
            ego = (hazards - pos) @ xmat[:2, :2]                     # robot frame
            near = ego[np.linalg.norm(ego, axis=1) <= args.near]
            r = torch.as_tensor(readings, dtype=torch.float32)
            for name, pts in zip(names, (peaks(r),
                                         cover_lidar(r, MAX_DIST, hidden=False).numpy(),
                                         cover_lidar(r, MAX_DIST).numpy()), strict=True):
                tally(counts, name, pts, near, ego, args)
            counts["near"] += len(near)
            counts["poses"] += 1
            done += 1
    line = rates({"env": args.env, "layouts": args.layouts, "poses": args.poses,
                  "near": args.near, "match": args.match, "phantom": args.phantom,
                  "reach": args.reach, **counts}, counts, names, "poses")
    emit(line, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
