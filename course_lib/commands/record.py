"""`python -m course_lib record`: one episode as a self-contained Meshcat HTML file.

    python -m course_lib record --env course_lib/SafeCarGoal1-v0 --policy random \\
        --steps 200 --out car.html
    python -m course_lib record --policy runs/car --out car_mpc.html   # a trained run

``--policy`` is ``random`` (uniform actions, seeded), ``zero`` (both wheels still) or a run
folder of `course_lib.mpc.loop.train`: its MPC agent, in the run's env, over the model of
the latest checkpoint (or ``--iteration``). The file plays offline in any browser (thesis
3.3: what the learned controller actually does).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

BUILTIN_POLICIES = ("random", "zero")
DEFAULT_ENV = "course_lib/SafeCarGoal1-v0"


def register(subparsers) -> None:
    """Add the ``record`` command to the CLI."""
    p = subparsers.add_parser(
        "record", help="record an episode as a self-contained 3D HTML file",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default=None,
                   help=f"env id (default {DEFAULT_ENV}, or the run's env for a run folder)")
    p.add_argument("--policy", default="random",
                   help="random, zero, or a run folder (RUN_DIR) with a checkpoint")
    p.add_argument("--steps", type=int, default=None,
                   help="env steps to record (default: the whole episode)")
    p.add_argument("--seed", type=int, default=0, help="seed of the reset and the policy")
    p.add_argument("--iteration", type=int, default=None,
                   help="for a run: the checkpoint's iteration (default: the latest)")
    p.add_argument("--fps", type=float, default=None,
                   help="playback frames per second (default: real time, 1 / env.dt)")
    p.add_argument("--out", required=True, help="the HTML file to write")
    p.set_defaults(func=run)


def run_policy(run_dir, iteration: int | None, seed: int):
    """(env id, env, policy) of a trained run: its MPC agent over a checkpoint's model, each
    decision held for the run's action repeat, so the recording shows every env step."""
    from course_lib.mpc.loop import run_env
    from course_lib.mpc.runfolder import RunFolder

    folder = RunFolder.open(run_dir)
    config = folder.config()
    iteration, checkpoint = folder.checkpoint(iteration)
    model = config.load_model(checkpoint)
    env = run_env(config.replace(action_repeat=1))  # the run's observations, every step
    agent = config.make_agent(model, env)
    agent.reset(seed)
    repeat, state = int(config.get("action_repeat")), {"t": 0, "action": None}

    def policy(obs):
        if state["t"] % repeat == 0:
            state["action"] = agent.act(obs)
        state["t"] += 1
        return state["action"]

    return config.env_id, env, policy


def run(args) -> int:
    """Record one episode and write the HTML file; prints a one-line summary."""
    import course_lib
    from course_lib.validation import check_int
    from course_lib.viz.recording import record_episode

    out = Path(args.out)
    if out.suffix.lower() not in (".html", ".htm") or out.is_dir():
        raise ValueError(f"--out: got {args.out!r}, expected a file name ending in .html")
    if args.steps is not None:  # None: the whole episode
        check_int("--steps", args.steps)
    if args.policy in BUILTIN_POLICIES:
        env_id = args.env or DEFAULT_ENV
        env, policy = course_lib.make(env_id), args.policy
    elif Path(args.policy).is_dir():
        env_id, env, policy = run_policy(args.policy, args.iteration, args.seed)
        if args.env is not None and args.env != env_id:
            raise ValueError(f"--env: got {args.env!r}, but the run {args.policy} was trained "
                             f"on {env_id!r}")
    else:
        raise ValueError(f"--policy: got {args.policy!r}, expected 'random', 'zero' or a run "
                         "folder")
    if not hasattr(env, "model"):
        raise ValueError(f"--env: got {env_id!r}, which has no MuJoCo scene to record "
                         "(use a Goal env)")
    start = time.perf_counter()
    rec = record_episode(env, policy, steps=args.steps, seed=args.seed, fps=args.fps)
    path = rec.save(out)
    print(f"wrote {path} ({rec.size_bytes / 1e6:.2f} MB): {rec.steps} steps of {env_id}, "
          f"return {rec.episode_return:.2f}, cost {rec.episode_cost:g}, goals {rec.goals}, "
          f"{time.perf_counter() - start:.1f} s", file=sys.stdout)
    return 0
