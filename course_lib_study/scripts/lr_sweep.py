"""Fig. 24-25's data: one random-action data set from SafeCarGoal1, the same network fitted
at several learning rates; writes the learning curves to a JSON file (atomically).

    python -m course_lib_study.scripts.lr_sweep --out runs/results/lr_sweep.json
"""

from __future__ import annotations

import argparse

import torch

import course_lib
from course_lib.models import collect_random
from course_lib.mpc.runfolder import atomic_write_json
from course_lib_study.reports.results import lr_sweep


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.lr_sweep",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="course_lib/SafeCarGoal1-v0")
    p.add_argument("--steps", type=int, default=20_000, help="random-action env steps")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--lrs", default="1e-2,1e-3,1e-4,1e-5", help="comma-separated rates")
    p.add_argument("--hidden-sizes", default="200,200,200")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    env = course_lib.make(args.env)
    buffer = collect_random(env, args.steps, seed=args.seed, progress=False)
    lrs = [float(x) for x in args.lrs.split(",")]
    hidden = tuple(int(x) for x in args.hidden_sizes.split(","))
    s, a = env.observation_space.shape[0], env.action_space.shape[0]
    curves = lr_sweep(buffer, lrs, s, a, epochs=args.epochs, hidden_sizes=hidden,
                      seed=args.seed)
    atomic_write_json(args.out, {"env": args.env, "steps": args.steps, "epochs": args.epochs,
                                 "curves": {str(k): v for k, v in curves.items()}})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
