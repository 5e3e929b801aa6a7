"""`python -m course_lib baseline trpo`: the model-free baseline (thesis 3.5).

    python -m course_lib baseline trpo --env course_lib/SafeCarGoal1-v0 --steps 1000000 \\
        --out runs/trpo_car

Writes the same progress.csv columns as an MPC run. Run it again with the same --out to
resume after an interruption (or with a larger --steps to extend it).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("baseline", help="train the model-free TRPO baseline",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("algorithm", choices=["trpo"], help="the baseline (unconstrained TRPO)")
    p.add_argument("--env", default="course_lib/SafeCarGoal1-v0", help="env id")
    p.add_argument("--steps", type=int, default=1_000_000, help="total env steps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-steps", type=int, default=4096, help="env steps per TRPO update")
    p.add_argument("--out", required=True, help="run folder (resumed when it exists)")
    p.add_argument("--quiet", action="store_true", help="no per-episode lines")
    p.set_defaults(func=run)


def check_out(out) -> None:
    """Read and check what a TRPO run folder holds before anything is written to it: a new
    folder must be empty; an existing run must be a TRPO run with readable files."""
    from course_lib.mpc.runfolder import RunFolder, read_json, read_progress

    out = Path(out)
    if not (out / "config.json").exists():
        RunFolder.fresh(out)
        return
    if read_json(out / "config.json").get("algorithm") != "trpo":
        raise ValueError(f"--out: {out} holds a run that is not a TRPO baseline (its "
                         "config.json has no \"algorithm\": \"trpo\"); choose another --out")
    read_json(out / "config.json", ("total_steps", "n_steps", "seed"))
    if (out / "progress.csv").exists():
        read_progress(out)
    if (out / "checkpoints" / "state.json").exists():
        read_json(out / "checkpoints" / "state.json", ("env_steps", "wall_s"))


def run(args) -> int:
    import course_lib
    from course_lib.baselines import TRPOConfig, train_trpo
    from course_lib.validation import check_choice

    check_choice("--env", args.env, course_lib.ENV_IDS)
    check_out(args.out)
    config = TRPOConfig(env_id=args.env, total_steps=args.steps, seed=args.seed,
                        n_steps=args.n_steps, batch_size=min(128, args.n_steps))
    out = train_trpo(args.out, config, progress=not args.quiet)
    print(f"TRPO run in {out}")
    return 0
