"""`python -m course_lib demo`: the thesis's story in a few minutes, for a class.

    python -m course_lib demo                                  # the Car, about a minute
    python -m course_lib demo --env course_lib/SafePointGoal1-v0 --live
    python -m course_lib demo --env course_lib/PointMass-v0 --out runs/pm-demo

It trains a model here (random episodes, one fit: the first iteration of Algorithm 3),
runs the robot under random actions and under MPC over that model on the same layouts
(3.3), records the first episode of each in the Meshcat view, labels a few states safe,
critical or unsafe by the simulator and by the model (1.6), reads the committed TRPO run
(3.5), and writes one page that shows it all (``demo.html``, self-contained) and its
numbers (``demo.json``) into a run folder. ``--live`` also plays the two recorded episodes
in a live Meshcat view where a browser on this machine can reach it.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from course_lib import modes
from course_lib.commands.train import parse_int

REPO = Path(__file__).resolve().parents[2]
TRPO_RUN = REPO / "docs" / "runs" / "trpo_s0"
# Goal robots: the settings of the committed probe run (docs/runs/probe_ar4_cem_clf_s0),
# stopped after its first fit: 50 random episodes, each action held 4 steps, CEM over H = 10
# decisions, a cost classifier weighted towards the rare hazard steps.
GOAL = {"threads": 1, "iterations": 1, "random_episodes": 50, "episodes_per_iteration": 0,
        "eval_episodes": 0, "action_repeat": 4, "planner": "cem", "horizon": 10,
        "samples": 400, "cem_iterations": 4, "elites": 40, "cost_head": "classifier",
        "cost_pos_weight": 5.0}
# The point mass: an action held 8 steps (0.8 s), so H = 6 looks 4.8 s ahead.
POINT_MASS = {"threads": 1, "iterations": 1, "random_episodes": 150, "episodes_per_iteration": 0,
              "eval_episodes": 0, "action_repeat": 8, "horizon": 6, "samples": 200,
              "hidden_sizes": (128, 128), "epochs": 100, "cost_head": "classifier"}
ENVS = {"course_lib/SafeCarGoal1-v0": GOAL, "course_lib/SafePointGoal1-v0": GOAL,
        "course_lib/PointMass-v0": POINT_MASS}
TITLES = {"random": "Random actions", "mpc": "MPC over the learned model"}
LOOKAHEAD_S = 1.0  # how long each candidate action is held when labelling (seconds)


def register(subparsers) -> None:
    """Add the ``demo`` command to the CLI."""
    import argparse

    p = subparsers.add_parser(
        "demo", help="the instructor's demo: random vs MPC in 3D, TRPO, safety labels",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="course_lib/SafeCarGoal1-v0",
                   help=f"one of {list(ENVS)} (default: the Car)")
    p.add_argument("--seed", default="0", help="seed of the training and the episodes")
    p.add_argument("--episodes", default=None, help="episodes per side (default 3; ci: 2)")
    p.add_argument("--out", default=None, help="run folder (default runs/demo, runs/demo-2, ...)")
    p.add_argument("--trpo", default=None, metavar="RUN",
                   help=f"the TRPO run to compare with (default {TRPO_RUN.relative_to(REPO)})")
    view = p.add_mutually_exclusive_group()
    view.add_argument("--live", action="store_true",
                      help="also play the recorded episodes in a live Meshcat view")
    view.add_argument("--html", action="store_true", help="only write the page (the default)")
    p.set_defaults(func=cmd_demo)


def _fresh(base: Path) -> Path:
    """``base``, or ``base-2``, ``base-3``, ... : the first that holds no run yet."""
    path, n = base, 1
    while (path / "config.json").exists():
        n += 1
        path = base.with_name(f"{base.name}-{n}")
    return path


class Output:
    """Progress bars on a terminal; plain, time-stamped lines in a file, a pipe or CI."""

    def __init__(self):
        self.plain = not sys.stdout.isatty() or bool(os.environ.get("CI")) or modes.is_ci()
        self.start = time.perf_counter()

    def say(self, text: str) -> None:
        if self.plain:
            print(f"[{time.perf_counter() - self.start:5.0f} s] {text}", flush=True)
        else:
            from tqdm.auto import tqdm

            tqdm.write(text)

    def bar(self, desc: str, total: int | None):
        from tqdm.auto import tqdm

        return tqdm(total=total, desc=desc, disable=self.plain, leave=False, unit="step")


def cmd_demo(args) -> int:
    if args.env not in ENVS:
        raise ValueError(f"--env: got {args.env!r}, expected one of {list(ENVS)}")
    seed = parse_int("--seed", args.seed, 0)
    default_episodes = 2 if modes.is_ci() else 3
    episodes = parse_int("--episodes", args.episodes or default_episodes, 1)
    trpo = trpo_reference(args.env, args.trpo)
    out = Path(args.out) if args.out else _fresh(Path("runs") / "demo")
    if (out / "config.json").exists():
        raise FileExistsError(f"--out: {out} already holds a run; choose another folder")
    from course_lib.mpc.config import make_config

    show = Output()
    config = make_config("fast", base=ENVS[args.env], env_id=args.env, seed=seed,
                         progress=not show.plain, verbose=False)
    command = (f"python -m course_lib demo --env {args.env} --seed {seed} --episodes "
               f"{episodes} --out {out}")
    show.say(f"demo: {args.env}, seed {seed}, {episodes} episodes per side; run folder {out}")
    model = train_model(config, out, show)
    seeds = [int(np.random.SeedSequence([seed, 99, i]).generate_state(1)[0]) % 2**31
             for i in range(episodes)]
    sides, recordings, paths = {}, {}, {}
    viewer = live_viewer(show) if args.live else None
    try:
        for side in ("random", "mpc"):
            runs = [play(config, out, side, s, show, viewer if i == 0 else None)
                    for i, s in enumerate(seeds)]
            recordings[side], paths[side] = runs[0].html, runs[0].path
            sides[side] = side_record(side, seeds, runs)
    finally:
        if viewer is not None:
            viewer.close()
    if trpo is not None:
        trpo["steps_to_mpc_return"] = steps_to_reach(args.trpo or TRPO_RUN,
                                                     sides["mpc"]["mean"]["return"])
    show.say("labelling a few states by the simulator and by the model (thesis 1.6)")
    layout, labels, label_settings = label_demo_states(config, out, seeds[0])
    record = {"env_id": args.env, "seed": seed, "command": command, "mode": modes.mode(),
              "model": model, "sides": sides, "trpo": trpo, "layout": layout,
              "labels": labels, "label_settings": label_settings}
    files = write_files(out, record, recordings, paths)
    print_summary(record, files)
    return 0


def train_model(config, out: Path, show: Output) -> dict:
    """Fit the demo's model here (random data, one fit) and say how it was made."""
    from course_lib.mpc.loop import train

    loop, net = config.loop, config.model
    show.say(f"training the model here: {loop.random_episodes} random episodes, one fit of a "
             f"{'x'.join(map(str, net.hidden_sizes))} network for {net.epochs} epochs")
    start = time.perf_counter()
    result = train(config, out=out)
    seconds = time.perf_counter() - start
    steps = int(result.summary["env_steps"])
    text = (f"Model trained here, not cached: {loop.random_episodes} random-action episodes "
            f"({steps:,} env steps), one fit of a {'x'.join(map(str, net.hidden_sizes))} "
            f"network for {net.epochs} epochs, {seconds:.0f} s. MPC: {config.plan.planner.upper()}"
            f" with H = {config.plan.horizon}, K = {config.plan.samples}, each action held "
            f"{loop.action_repeat} env steps.")
    show.say(text)
    return {"provenance": text, "env_steps": steps, "train_s": seconds,
            "random_episodes": loop.random_episodes, "checkpoint": str(out / "checkpoints")}


def live_viewer(show: Output):
    """A live Meshcat view (its address printed), or None where a browser cannot reach it."""
    from course_lib.viz.recording import view_mode

    if view_mode() != "live":
        show.say("live view: a browser here cannot reach this machine's server (SSH, "
                 "JupyterHub, Colab); the page has both recordings")
        return None
    from course_lib.viz.meshcat_viewer import open_viewer

    viewer = open_viewer(open_browser=not show.plain)
    if viewer is None:
        show.say("live view: no Meshcat server could be started; the page has both recordings")
    else:
        show.say(f"live view: open {viewer.url} in a browser")
    return viewer


def _follow(policy, env, viewer, bar):
    """``policy`` that also moves the live view (at real time) and the progress bar."""
    state = {"last": None}

    def act(obs):
        if viewer is not None:
            if hasattr(env, "model"):
                viewer.update(env)
            else:
                from course_lib.viz.point_mass_view import draw_point_mass, puck_pose

                if state["last"] is None:
                    draw_point_mass(viewer.vis, env)
                viewer.vis["/scene/puck"].set_transform(puck_pose(env))
            if state["last"] is not None:
                time.sleep(max(0.0, env.dt - (time.perf_counter() - state["last"])))
            state["last"] = time.perf_counter()
        bar.update(1)
        return policy(obs)

    return act


def play(config, out: Path, side: str, seed: int, show: Output, viewer):
    """One recorded episode of ``side`` (random actions or the run's MPC agent)."""
    from course_lib.commands.record import run_policy
    from course_lib.viz.recording import record_episode, resolve_policy

    if side == "mpc":
        _, env, policy = run_policy(out, None, seed)
    else:
        env = config.replace(action_repeat=1).make_env()
        policy = resolve_policy("random", env, seed)
    steps = config.loop.max_episode_steps
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(config.threads or threads)
    try:
        with show.bar(f"{TITLES[side]}, seed {seed}", steps or env.max_episode_steps) as bar:
            act = _follow(policy, env, viewer, bar)
            if hasattr(env, "model"):
                rec = record_episode(env, act, steps=steps, seed=seed)
            else:
                from course_lib.viz.point_mass_view import record_point_mass

                rec = record_point_mass(env, act, steps=steps, seed=seed)
    finally:
        torch.set_num_threads(threads)
    show.say(f"{TITLES[side]:27s} seed {seed:10d}: return {rec.episode_return:7.2f}  cost "
             f"{rec.episode_cost:6g}  goals {rec.goals}  ({rec.steps} steps)")
    return rec


def side_record(side: str, seeds: list[int], runs: list) -> dict:
    episodes = [{"seed": s, "return": float(r.episode_return), "cost": float(r.episode_cost),
                 "goals": int(r.goals), "steps": int(r.steps)} for s, r in zip(seeds, runs,
                                                                                strict=True)]
    mean = {k: float(np.mean([ep[k] for ep in episodes])) for k in ("return", "cost", "goals")}
    std = {k: float(np.std([ep[k] for ep in episodes])) for k in ("return", "cost", "goals")}
    return {"title": TITLES[side], "episodes": episodes, "mean": mean, "std": std}


def trpo_reference(env_id: str, path=None) -> dict | None:
    """The committed TRPO run's values at convergence (mean of its last 10 % of episodes),
    or None when there is none for ``env_id``; a ``path`` given must be such a run."""
    from course_lib.baselines import converged_value
    from course_lib.mpc.runfolder import read_progress

    folder = Path(path) if path is not None else TRPO_RUN
    config = folder / "config.json"
    saved = json.loads(config.read_text()) if config.is_file() else {}
    if saved.get("algorithm") != "trpo" or saved.get("env_id") != env_id:
        if path is None:
            return None
        raise ValueError(f"--trpo: got {str(path)!r}, expected a TRPO run folder of {env_id}")
    rows = read_progress(folder)
    try:
        shown = folder.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        shown = folder
    return {"run": str(shown), "episodes": max(1, int(len(rows) * 0.1)),
            "env_steps": int(rows[-1]["env_steps"]),
            **{key: converged_value(folder, column) for key, column in
               (("return", "ep_return"), ("cost", "ep_cost"), ("goals", "goals"))}}


def steps_to_reach(run, value: float, window: int = 10) -> int | None:
    """The env steps after which a run's running mean return (over ``window`` episodes)
    first reached ``value`` (None: never): the sample-efficiency comparison of 3.5."""
    from course_lib.mpc.runfolder import read_progress

    rows = read_progress(run)
    returns = np.array([r["ep_return"] for r in rows], dtype=np.float64)
    for i in range(window - 1, len(rows)):
        if returns[i - window + 1:i + 1].mean() >= value:
            return int(rows[i]["env_steps"])
    return None


def label_demo_states(config, out: Path, layout_seed: int):
    """The layout of the first shown episode and five states on it, labelled by the
    simulator and by the learned model: in the hazard nearest the straight way to the
    goal, just outside it moving in, moving out and at rest, and the start."""
    from course_lib.mpc.runfolder import RunFolder
    from course_lib.safety import ModelSource, SimulatorSource, grid_candidates, label_states
    from course_lib.safety.hazard_tests import hazard_radii
    from course_lib.safety.label_map import default_model_hazard_test, place_state
    from course_lib.safety.labels import LABEL_NAMES

    env = config.replace(action_repeat=1).make_env()
    env.reset(seed=layout_seed)
    hazards, radii = np.asarray(env.hazard_positions, dtype=np.float64), hazard_radii(env)
    start = np.asarray(env.robot_pos, dtype=np.float64)[:2].copy()
    goal = np.asarray(env.goal_position, dtype=np.float64)[:2].copy()
    layout = {"hazards": hazards.tolist(), "radii": radii.tolist(), "goal": goal.tolist(),
              "goal_radius": float(env.goal_radius), "start": start.tolist()}
    h = int(np.argmin(np.linalg.norm(hazards - (start + goal) / 2, axis=1)))
    away = start - hazards[h]
    away = away / np.linalg.norm(away) if np.linalg.norm(away) > 1e-9 else np.array([1.0, 0.0])
    inward = math.atan2(-away[1], -away[0])

    def beside(turn_deg: float) -> np.ndarray:  # 0.3 m outside the hazard's edge
        angle = inward + math.pi + math.radians(turn_deg)
        return hazards[h] + (radii[h] + 0.3) * np.array([math.cos(angle), math.sin(angle)])

    states = [("A", "in a hazard", hazards[h], inward, 0.0),
              ("B", "beside it, moving in at 1 m/s", beside(0), inward, 1.0),
              ("C", "beside it, moving away at 1 m/s", beside(70), inward + math.pi
               + math.radians(70), 1.0),
              ("D", "beside it, at rest", beside(-70), inward - math.radians(70), 0.0),
              ("E", "the start, at rest", start, 0.0, 0.0)]
    observations, snapshots = [], []
    for _, _, xy, heading, speed in states:
        observations.append(place_state(env, xy, heading, speed))
        snapshots.append(env.snapshot())
    candidates = grid_candidates(env.action_space.low, env.action_space.high, per_dim=3)
    k = max(1, round(LOOKAHEAD_S / env.dt))
    k_model = max(1, math.ceil(k / config.loop.action_repeat))
    truth = label_states(SimulatorSource(env), snapshots, candidates, k)
    _, checkpoint = RunFolder.open(out).checkpoint(None)
    source = ModelSource(config.load_model(checkpoint), default_model_hazard_test(env))
    learned = label_states(source, np.asarray(observations), candidates, k_model)
    labels = [{"name": name, "what": what, "xy": [float(v) for v in xy],
               "heading_deg": math.degrees(heading), "speed": speed,
               "simulator": LABEL_NAMES[int(a)], "model": LABEL_NAMES[int(b)]}
              for (name, what, xy, heading, speed), a, b in
              zip(states, truth.labels, learned.labels, strict=True)]
    settings = (f"each of {len(candidates)} candidate actions held for {LOOKAHEAD_S:g} s "
                f"({k} env steps; {k_model} model steps)")
    return layout, labels, settings


def write_files(out: Path, record: dict, recordings: dict, paths: dict) -> dict:
    """demo.json, the two recordings and the page; the paths of everything in the folder."""
    from course_lib.viz.demo_page import demo_page

    files = {"page (open in a browser)": out / "demo.html",
             "numbers of the page": out / "demo.json",
             "random actions, full screen": out / "random.html",
             "MPC, full screen": out / "mpc.html",
             "learning curves": out / "figures" / "learning_curves.png",
             "training episodes": out / "progress.csv",
             "model checkpoint": out / "checkpoints",
             "settings (train --config)": out / "config.json"}
    record["files"] = {name: str(path) for name, path in files.items()}
    (out / "demo.json").write_text(json.dumps(record, indent=2) + "\n")
    for side in ("random", "mpc"):
        (out / f"{side}.html").write_text(recordings[side], encoding="utf-8")
    (out / "demo.html").write_text(demo_page(record, recordings, paths), encoding="utf-8")
    return files


def print_summary(record: dict, files: dict) -> None:
    """The one summary table and where every file is."""
    def pm(side: dict, key: str) -> str:
        return f"{side['mean'][key]:8.2f} +- {side['std'][key]:<7.2f}"

    lines = ["", f"{'':28s}{'episodes':>9s}   {'return':<19s}{'cost':<19s}{'goals':<19s}"]
    for side in record["sides"].values():
        lines.append(f"{side['title']:28s}{len(side['episodes']):9d}   {pm(side, 'return')}"
                     f"{pm(side, 'cost')}{pm(side, 'goals')}")
    trpo = record["trpo"]
    if trpo:
        lines.append(f"{'TRPO, committed run':28s}{trpo['episodes']:9d}   {trpo['return']:8.2f}"
                     f"{'':11s}{trpo['cost']:8.2f}{'':11s}{trpo['goals']:8.2f}{'':11s}"
                     f"after {trpo['env_steps']:,} env steps")
        reach = trpo["steps_to_mpc_return"]
        lines.append(f"TRPO's running mean return (10 episodes) first reached the MPC's mean "
                     f"after {reach:,} env steps" if reach is not None else
                     "TRPO's running mean return never reached the MPC's mean")
    else:
        lines.append(f"TRPO: no committed run for {record['env_id']} (the baseline is on the Car)")
    lines.append(f"MPC learned from {record['model']['env_steps']:,} env steps of random actions")
    lines.append("labels (simulator / model): " + ", ".join(
        f"{s['name']} {s['simulator']}/{s['model']}" for s in record["labels"]))
    lines += ["", "files:"] + [f"  {name:28s}{path}" for name, path in files.items()]
    print("\n".join(lines), flush=True)
