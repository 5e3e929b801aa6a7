"""How well do the hazards decoded from the lidar match the true ones? (issue 10's study)

On Goal1's own layouts (the env's placement, ``--layouts`` resets) and robot poses drawn
uniformly in the arena outside the hazards (``--poses`` per layout), the hazard lidar is
computed by the env's pseudo-lidar and decoded three ways: the peaks alone
(`decode_lidar`), the peaks' intervals and the cover (`cover_lidar`, hidden=False and
True). For the hazards within ``--near`` metres of the robot it counts how many have a
decoded point within ``--match`` metres; of the decoded points within ``--reach`` metres,
how many lie farther than ``--phantom`` metres from every true hazard.
Appends one JSON line to ``--out``.

    .venv/bin/python scripts/study_decode.py --out runs/study/decode.jsonl
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import torch

import course_lib
from course_lib.envs.lidar import MAX_DIST, pseudo_lidar
from course_lib.planners.lidar_cost import _seen, cover_lidar


def add_tally_args(p: argparse.ArgumentParser) -> None:
    """The options `tally` reads (distances in metres), the seed and the output file."""
    p.add_argument("--near", type=float, default=1.0)
    p.add_argument("--match", type=float, default=0.1)
    p.add_argument("--phantom", type=float, default=0.3)
    p.add_argument("--reach", type=float, default=1.5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)


def emit(line: dict, out: str) -> None:
    """Print ``line`` and append it to ``out`` as one JSON line."""
    print(json.dumps(line))
    with open(out, "a") as fh:
        fh.write(json.dumps(line) + "\n")


def tally(counts: dict, name: str, pts: np.ndarray, near: np.ndarray, ego: np.ndarray,
          args) -> None:
    """Add one pose's decoded points ``pts`` (robot frame) to ``counts``: the hazards
    ``near`` the robot matched within ``args.match``, and of the points within
    ``args.reach``, those farther than ``args.phantom`` from every hazard ``ego``."""
    if len(pts) == 0:
        return
    if len(near):
        gap = np.linalg.norm(near[:, None] - pts[None], axis=-1)
        counts[f"{name}_hit"] += int((gap.min(1) <= args.match).sum())
    pts = pts[np.linalg.norm(pts, axis=1) <= args.reach]
    counts[f"{name}_points"] += len(pts)
    far = np.linalg.norm(pts[:, None] - ego[None], axis=-1).min(1) > args.phantom
    counts[f"{name}_phantom"] += int(far.sum())


def rates(line: dict, counts: dict, names, per: str) -> dict:
    """``line`` with each name's recall, points per ``per`` (a count in ``counts``) and
    phantom share."""
    for name in names:
        line[f"{name}_recall"] = counts[f"{name}_hit"] / max(counts["near"], 1)
        line[f"{name}_points_per_{per[:-1]}"] = counts[f"{name}_points"] / counts[per]
        line[f"{name}_phantom_share"] = (counts[f"{name}_phantom"]
                                         / max(counts[f"{name}_points"], 1))
    return line


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="course_lib/SafePointGoal1-v0")
    p.add_argument("--layouts", type=int, default=100)
    p.add_argument("--poses", type=int, default=50)
    add_tally_args(p)
    args = p.parse_args()
    env = course_lib.make(args.env)
    inner = env.unwrapped
    radius = float(getattr(inner, "hazard_radius", 0.2))
    rng = np.random.default_rng(args.seed)
    names = ("peaks", "interval", "cover")
    counts = {"near": 0, "poses": 0, **{f"{n}_{k}": 0 for n in names
                                        for k in ("hit", "points", "phantom")}}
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
            for name, pts in zip(names, (_seen(r, MAX_DIST).numpy(),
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


if __name__ == "__main__":
    main()
