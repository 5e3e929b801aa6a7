"""`python -m course_lib baseline trpo`: the model-free baseline (thesis 3.5).

    python -m course_lib baseline trpo --env course_lib/SafeCarGoal1-v0 --steps 1000000 \\
        --out runs/trpo_car

Writes the same progress.csv columns as an MPC run. Run it again with the same --out to
resume after an interruption (or with a larger --steps to extend it).
"""

from __future__ import annotations

import argparse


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


def run(args) -> int:
    import course_lib
    from course_lib.baselines import TRPOConfig, train_trpo
    from course_lib.validation import check_choice

    check_choice("--env", args.env, course_lib.ENV_IDS)
    config = TRPOConfig(env_id=args.env, total_steps=args.steps, seed=args.seed,
                        n_steps=args.n_steps, batch_size=min(128, args.n_steps))
    out = train_trpo(args.out, config, progress=not args.quiet)
    print(f"TRPO run in {out}")
    return 0
