"""The study page's summary of the ``best`` and ``learned`` presets against the study's
target: return at least R at cost at most 5 within 200,000 env steps and two hours on
the 2-core CPU, from the runs of each preset (and, for ``best``, from models replayed
under the preset as it is now). `target_rows` gives the same numbers as data, with
standard errors: docs/runs/study/targets.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from course_lib.mpc.runfolder import read_progress
from course_lib_study.config import StudyConfig, make_config
from course_lib_study.reports.closed_loop import closed_loop_rows, settings
from course_lib_study.reports.results import final_episodes
from course_lib_study.reports.runs import (
    continued_from,
    episode_means,
    flat_settings,
    fork_record,
    read_jsonl,
    run_config,
)

# The target: return at least R at cost at most 5 within 200,000 env steps ...
TARGET_RETURN = {"course_lib/SafeCarGoal1-v0": 20.0, "course_lib/SafePointGoal1-v0": 15.0}
# ... and in at most TARGET_HOURS of the run's wall time on the 2-core CPU (the loop's
# own clock, evaluation episodes included)
TARGET_COST, TARGET_STEPS, TARGET_HOURS = 5.0, 200_000, 2.0
# ... on the mean of this many training seeds
TARGET_SEEDS = 3
# The presets held against the target, in the order of the rows
TARGET_PRESETS = ("best", "learned")
# Settings that do not make a run another preset's: its seed, the machine it ran on, and
# the sizes of the random phase, of a round and of the evaluation
RUN_ONLY = frozenset({"seed", "device", "threads", "progress", "verbose", "random_episodes",
                      "episodes_per_iteration", "eval_episodes"})


def is_preset(config, preset: str, mode: str = "interactive") -> bool:
    """Whether a run was started with ``preset``'s settings (as `make_config` gives them
    under ``mode``) and number of rounds; the settings in `RUN_ONLY` aside."""
    full = flat_settings(config)
    ref = flat_settings(make_config(preset, mode=mode, env_id=full["env_id"]))
    return all(full[k] == ref[k] for k in full.keys() - RUN_ONLY)


def preset_config(run: Path) -> StudyConfig:
    """A run's config as the preset check sees it: a fork that continues its source
    unchanged counts with its source's number of rounds (it is that run, continued)."""
    config = run_config(run)
    source = continued_from(run)
    if source is not None and (run.parent / source / "config.json").exists():
        config = config.replace(iterations=run_config(run.parent / source).loop.iterations)
    return config


def replayed_lines(study: Path | None, targets: dict[str, float], mode: str) -> list[str]:
    """Lines for runs whose model, played under the preset as it is now on the run's own
    evaluation episodes (lever rows with ``episode_seeds == "eval"``), stands for a run
    of that preset: the random phase and the fit do not depend on the planner, and an
    unchanged planner repeats the run's evaluation exactly
    (course_lib_study/tests/test_planner_probe.py)."""
    if study is None or not Path(study).is_dir():
        return []
    per_env, lines = {}, []
    for path in sorted(Path(study).glob("levers*.jsonl")):
        for row in read_jsonl(path):
            run = Path(study) / Path(str(row["run"])).name
            if row.get("episode_seeds") != "eval" or not (run / "config.json").exists():
                continue
            config = preset_config(run).replace(**row["set"])
            env_id = config.env_id
            if env_id not in targets or not is_preset(config, "best", mode):
                continue
            progress = read_progress(run)
            steps = max(r["env_steps"] for r in progress)
            hours = max(r["wall_s"] for r in progress) / 3600
            m = episode_means(row["episodes"])
            per_env.setdefault(env_id, []).append((m, steps, hours))
            lines.append(f"* `{run.name}`'s model under the preset as it is now "
                         f"({env_id.split('/')[-1]}; its changes: "
                         + ", ".join(f"{k}={v}" for k, v in row["set"].items())
                         + f"), on the run's own {len(row['episodes'])} evaluation "
                         f"episodes: return {m['ep_return']:.2f}, cost {m['ep_cost']:.1f} "
                         f"(median {m['cost_median']:.0f}), goals {m['goals']:.1f}; the run "
                         f"took {steps:,} env steps and {hours:.1f} h.")
    for env_id, items in per_env.items():
        if len(items) < 2:
            continue
        ret = np.asarray([m["ep_return"] for m, _, _ in items])
        cost = np.asarray([m["ep_cost"] for m, _, _ in items])
        met = (ret.mean() >= targets[env_id] and cost.mean() <= TARGET_COST
               and max(st for _, st, _ in items) <= TARGET_STEPS
               and all(h <= TARGET_HOURS for _, _, h in items))
        lines.append(f"* {env_id.split('/')[-1]}, the preset as it is now, {len(items)} "
                     f"training seeds (the runs above, replayed): return {ret.mean():.2f} ± "
                     f"{ret.std():.2f}, cost {cost.mean():.1f} ± {cost.std():.1f}. Target on "
                     f"the seeds' mean: {'met' if met else 'not met'}.")
    return lines


def preset_runs(runs: list[Path], preset: str, mode: str = "interactive") -> list[Path]:
    """The runs of ``runs`` that count for ``preset``: started with its settings, with
    evaluation episodes (a run without only fitted models for the lever tables), and not
    a fork with changes (a paired probe, not a new run). A fork that changes nothing
    continues its source and stands in for it (its rounds include the source's)."""
    source = {r: continued_from(r) for r in runs}
    chosen = [r for r in runs if is_preset(preset_config(r), preset, mode)
              and (fork_record(r) is None or source[r])
              and preset_config(r).loop.eval_episodes > 0]
    continued = {source[r] for r in chosen if source[r]}
    return [r for r in chosen if r.name not in continued]


def finished_run(run: Path) -> dict | None:
    """A run's final evaluation (`final_episodes`) with its env, training seed, env steps
    and hours of its own wall clock; None while its last iteration is not done."""
    cfg = run_config(run)
    summary = run / "summary.json"
    reached = json.loads(summary.read_text()).get("iteration", 0) if summary.exists() else 0
    if reached < cfg.loop.iterations:
        return None
    _, episodes = final_episodes(run)
    progress = read_progress(run)
    return {"run": run.name, "env_id": cfg.env_id, "seed": cfg.seed, "episodes": episodes,
            "means": episode_means(episodes),
            "env_steps": max(r["env_steps"] for r in progress),
            "hours": max(r["wall_s"] for r in progress) / 3600}


def _met(ret: float, cost: float, steps: int, hours: float, goal: float) -> bool:
    return ret >= goal and cost <= TARGET_COST and steps <= TARGET_STEPS and hours <= TARGET_HOURS


def _round(x) -> float | None:
    return None if x is None else round(float(x), 4)


def target_row(preset: str, env_id: str, done: list[dict], goal: float) -> dict:
    """One row of `target_rows` from the finished runs ``done`` of one preset and env."""
    done = sorted(done, key=lambda f: (f["seed"], f["run"]))
    row = {"preset": preset, "env": env_id, "runs": [f["run"] for f in done],
           "seeds": [f["seed"] for f in done], "episodes": [len(f["episodes"]) for f in done],
           "target_return": goal, "target_cost": TARGET_COST,
           "target_env_steps": TARGET_STEPS, "target_hours": TARGET_HOURS,
           "target_seeds": TARGET_SEEDS}
    numbers = {}
    for key, name in (("ep_return", "return"), ("ep_cost", "cost"), ("goals", "goals")):
        means = np.asarray([f["means"][key] for f in done])
        numbers[f"{name}_mean"] = means.mean() if done else None
        if len(done) >= 2:  # the spread of the seeds' means
            numbers[f"{name}_se"] = means.std(ddof=1) / np.sqrt(len(done))
        elif done and len(done[0]["episodes"]) >= 2:  # one seed: its episodes' spread
            values = np.asarray([e[key] for e in done[0]["episodes"]], dtype=np.float64)
            numbers[f"{name}_se"] = values.std(ddof=1) / np.sqrt(len(values))
        else:
            numbers[f"{name}_se"] = None
    del numbers["goals_se"]
    steps = max(f["env_steps"] for f in done) if done else None
    hours = max(f["hours"] for f in done) if done else None
    row.update({k: _round(v) for k, v in numbers.items()},
               env_steps=None if steps is None else int(steps), wall_hours=_round(hours),
               se_over=("seeds" if len(done) >= 2 else "episodes") if done else None,
               met=len(done) >= TARGET_SEEDS and bool(_met(
                   numbers["return_mean"], numbers["cost_mean"], steps, hours, goal)))
    return row


def target_rows(runs: list[Path], targets: dict[str, float] = TARGET_RETURN,
                mode: str = "interactive") -> list[dict]:
    """One row per preset of `TARGET_PRESETS` and env of ``targets`` (in that order), from
    the finished runs of the preset (`preset_runs`): the means over the training seeds of
    each seed's mean over its final evaluation episodes, their standard error (over the
    seeds' means with two seeds or more, over the episodes with one), the most env steps
    and hours of any run, and whether the seeds' mean meets the target."""
    rows = []
    for preset in TARGET_PRESETS:
        done = [f for f in map(finished_run, preset_runs(runs, preset, mode)) if f]
        rows += [target_row(preset, env_id, [f for f in done if f["env_id"] == env_id], goal)
                 for env_id, goal in targets.items()]
    return rows


def run_lines(runs: list[Path], preset: str, targets: dict[str, float],
              mode: str) -> list[str]:
    """A line per run of ``preset`` (one in progress is named, not counted) and, per env
    with two seeds or more, one for the mean over the seeds."""
    lines, per_env = [], {}
    for run in preset_runs(runs, preset, mode):
        name = (f"`{run.name}` (`{continued_from(run)}` continued unchanged)"
                if continued_from(run) else f"`{run.name}`")
        f = finished_run(run)
        if f is None:
            done = closed_loop_rows(run)
            if done:
                r, total = done[-1], run_config(run).loop.iterations
                lines.append(f"* {name}: in progress, so not counted below; at "
                             f"iteration {r['iteration']} of {total} "
                             f"({r['env_steps']:,} env steps) return {r['ep_return']:.2f}, "
                             f"cost {r['ep_cost']:.1f}, goals {r['goals']:.1f} over "
                             f"{r['episodes']} episodes.")
            continue
        env_id, m, steps, hours = f["env_id"], f["means"], f["env_steps"], f["hours"]
        goal = targets.get(env_id)
        if goal is None:
            continue
        per_env.setdefault(env_id, []).append(f)
        met = _met(m["ep_return"], m["ep_cost"], steps, hours, goal)
        lines.append(f"* {name} ({env_id.split('/')[-1]}): return {m['ep_return']:.2f}, "
                     f"cost {m['ep_cost']:.1f} (median {m['cost_median']:.0f}), goals "
                     f"{m['goals']:.1f} over {len(f['episodes'])} episodes after {steps:,} "
                     f"env steps and {hours:.1f} h. Target: return ≥ {goal:.0f} at cost ≤ "
                     f"{TARGET_COST:.0f} within {TARGET_STEPS:,} steps and {TARGET_HOURS:.0f} "
                     f"h: {'met' if met else 'not met'}.")
    for env_id, items in per_env.items():
        if len(items) < 2:
            continue
        row = target_row(preset, env_id, items, targets[env_id])
        spread = {k: np.asarray([f["means"][k] for f in items]).std() for k in
                  ("ep_return", "ep_cost", "goals")}
        lines.append(f"* {env_id.split('/')[-1]}, {len(items)} training seeds: return "
                     f"{row['return_mean']:.2f} ± {spread['ep_return']:.2f}, "
                     f"cost {row['cost_mean']:.1f} ± {spread['ep_cost']:.1f}, goals "
                     f"{row['goals_mean']:.1f} ± {spread['goals']:.1f} "
                     "(mean of the seeds' means ± their spread), after at most "
                     f"{row['env_steps']:,} env steps. Target on the seeds' "
                     f"mean: {'met' if row['met'] else 'not met'}.")
    return lines


def target_lines(runs: list[Path], targets: dict[str, float] = TARGET_RETURN,
                 mode: str = "interactive", study: Path | None = None) -> list[str]:
    """The section "The `best` and `learned` presets against the target": each finished
    run of a preset (a fork that only goes on stands in for its source), the mean over
    training seeds, and the models of ``study``'s lever files replayed under ``best`` as
    it is now."""
    best = run_lines(runs, "best", targets, mode)
    replayed = replayed_lines(study, targets, mode)
    learned = run_lines(runs, "learned", targets, mode)
    if not best and not replayed and not learned:
        return []
    now = {}
    for env_id in targets:
        preset = make_config("best", mode="interactive", env_id=env_id)
        now[env_id.split("/")[-1]] = (f"{settings(preset)}, "
                                      f"iterations={preset.loop.iterations}")
    learned_intro = ("The `learned` preset (docs/learned.md: the planner's cost and reward "
                     "are networks learned from the agent's own data), counted the same way"
                     + (":" if learned else ": none of its runs is committed yet."))
    return ["### The `best` and `learned` presets against the target", "",
            "The `best` preset as it is now, as the settings that differ from `fast`: "
            + "; ".join(f"{name}: {text}" for name, text in now.items()) + ".", "",
            "Runs started with the preset's settings and number of rounds (the sizes "
            "of the random phase and of a round, and the evaluation counts, may be smaller); "
            "the last iteration's evaluation episodes and, where run, the separate "
            "evaluation of the final model. A fork that changes nothing but the number of "
            "rounds is the same run continued: it stands in for its source, with all its "
            "rounds. "
            "Hours are the run's own wall clock (a fork's include its source's), its "
            "evaluation episodes included; the study ran two or more jobs at a time on the "
            "two cores, one thread each. Where the preset's planner changed after its "
            "runs, those runs' models (the planner does not shape the random phase or the "
            "fit) are played under the preset as it is now on the runs' own evaluation "
            "episodes (`course_lib_study.scripts.planner_probe --episode-seeds eval`; with the "
            "planner unchanged "
            "this repeats the run's evaluation exactly) and listed as replayed.", "",
            *best, *replayed, "", learned_intro, "", *learned, *([""] if learned else []),
            "The runs' numbers (not the replayed ones) are also in "
            "docs/runs/study/targets.json, one row per preset and env, with the standard "
            "error over the seeds' means (over the episodes of a single seed).", ""]
