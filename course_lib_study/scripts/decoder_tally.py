"""The decoder studies' tally (`study_decode`, `study_memory`): of the true hazards near
the robot, how many a decoding of the lidar finds, and how many of its points lie far
from every hazard (phantoms)."""

from __future__ import annotations

import argparse
import json

import numpy as np


def add_tally_args(p: argparse.ArgumentParser) -> None:
    """The options `tally` reads (distances in metres), the seed and the output file."""
    p.add_argument("--near", type=float, default=1.0,
                   help="hazards within this distance of the robot are counted")
    p.add_argument("--match", type=float, default=0.1,
                   help="a hazard is found when a decoded point lies this close")
    p.add_argument("--phantom", type=float, default=0.3,
                   help="a decoded point this far from every hazard is a phantom")
    p.add_argument("--reach", type=float, default=1.5,
                   help="decoded points within this distance of the robot are counted")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="JSON-lines file the result is appended to")


def emit(line: dict, out: str) -> None:
    """Print ``line`` and append it to ``out`` as one JSON line."""
    print(json.dumps(line))
    with open(out, "a") as fh:
        fh.write(json.dumps(line) + "\n")


def new_counts(names, per: str) -> dict:
    """Zero counts for the decodings ``names`` and for ``per`` (poses or decisions)."""
    return {"near": 0, per: 0, **{f"{n}_{k}": 0 for n in names
                                  for k in ("hit", "points", "phantom")}}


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
