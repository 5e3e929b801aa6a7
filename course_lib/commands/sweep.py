"""Command ``sweep``: a sweep file's trials on Ray, then their summary::

    python -m course_lib sweep sweeps/ci.toml --out runs/ci        # local Ray, a core each
    python -m course_lib sweep sweeps/ci.toml --out runs/ci --address auto   # a running cluster
    python -m course_lib sweep --summary --out runs/ci             # the summary again

A bad sweep file ends in one line naming its key before anything is written. Stopped
anywhere (Ctrl-C, a killed driver), the same command continues: finished trials are kept
and the others resume from their run folders.
"""

from __future__ import annotations


def cmd_sweep(args) -> int:
    from pathlib import Path

    from course_lib.commands.train import parse_int
    from course_lib.sweep import runner, summary
    from course_lib.sweep.spec import load

    statuses = []
    if args.summary:  # what OUT holds (under the spec's trials, if one is given)
        if args.spec is not None and Path(args.out).is_dir():
            runner.write_plan(load(args.spec, args.out))
    elif args.spec is None:
        raise ValueError("SPEC: got nothing, expected a sweep file (or --summary)")
    else:
        cpus = None if args.cpus is None else parse_int("--cpus", args.cpus, 1)
        sweep = load(args.spec, args.out)  # checks everything before anything is written
        print(f"sweep: {len(sweep.trials)} trials, {len(sweep.steps)} steps into {sweep.out}")
        statuses = runner.run(sweep, address=args.address, cpus=cpus,
                              progress=not args.no_progress)
    text, files = summary.write(args.out)
    print(text + "wrote " + ", ".join(str(f) for f in files))
    failed = [s["name"] for s in statuses if not s["ok"]]
    if failed:
        print(f"{len(failed)} failed: {', '.join(failed[:5])}")
    return 1 if failed else 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep", help="run a sweep file's settings x seeds on Ray, then summarize them",
        description="Run every trial of a sweep file (a grid or list of settings, times "
                    "seeds) as an ordinary run folder OUT/NAME, on a local Ray (one trial "
                    "per core) or a Ray cluster; resumable; ends with a summary table "
                    "(OUT/summary.md, .csv) and plot (OUT/summary.png).")
    p.add_argument("spec", nargs="?", default=None, help="the sweep file (TOML), e.g. "
                   "sweeps/ci.toml")
    p.add_argument("--out", required=True, help="the sweep's folder (one run folder per trial)")
    p.add_argument("--address", default=None,
                   help="a running Ray cluster to join (host:port or auto; default "
                        "RAY_ADDRESS, else a local Ray on this machine)")
    p.add_argument("--cpus", default=None, help="CPUs of the local Ray (default: every core)")
    p.add_argument("--summary", action="store_true",
                   help="run nothing: write the summary of what OUT holds")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
