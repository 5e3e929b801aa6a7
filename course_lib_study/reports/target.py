"""The study page's summary of the ``best`` preset against the study's target: return
at least R at cost at most 5 within 200,000 env steps and two hours on the 2-core CPU,
from the runs of the preset and from models replayed under the preset as it is now."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from course_lib.mpc.runfolder import read_progress
from course_lib_study.config import StudyConfig, make_config
from course_lib_study.reports.closed_loop import SHOWN, closed_loop_rows, settings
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


def is_best(config, mode: str = "interactive") -> bool:
    """Whether a run was started with the ``best`` preset's settings and number of rounds
    (the sizes of the random phase and of a round, and the evaluation, aside)."""
    full = flat_settings(config)
    ref = flat_settings(make_config("best", mode=mode, env_id=full["env_id"]))
    keys = (set(SHOWN) - {"random_episodes", "episodes_per_iteration"}) | {"iterations"}
    return all(full[k] == ref[k] for k in keys) and full["env_id"] == ref["env_id"]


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
            if env_id not in targets or not is_best(config, mode):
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


def target_lines(runs: list[Path], targets: dict[str, float] = TARGET_RETURN,
                 mode: str = "interactive", study: Path | None = None) -> list[str]:
    """The section "The `best` preset against the target": each finished run of the preset
    (a fork that only goes on stands in for its source), the mean over training seeds, and
    the models of ``study``'s lever files replayed under the preset as it is now."""
    # a fork with changes is a paired probe, not a new run; one without continues its
    # source, and then stands in for it (its rounds include the source's)
    source = {r: continued_from(r) for r in runs}
    # (a run with no evaluation episodes only fitted models for the lever tables)
    best = [r for r in runs if is_best(preset_config(r), mode)
            and (fork_record(r) is None or source[r])
            and preset_config(r).loop.eval_episodes > 0]
    continued = {source[r] for r in best if source[r]}
    best = [r for r in best if r.name not in continued]
    replayed = replayed_lines(study, targets, mode)
    if not best and not replayed:
        return []
    lines, per_env, hours_of = [], {}, {}
    for run in best:
        name = (f"`{run.name}` (`{source[run]}` continued unchanged)" if source[run]
                else f"`{run.name}`")
        cfg = run_config(run)
        summary = run / "summary.json"
        reached = json.loads(summary.read_text()).get("iteration", 0) if summary.exists() else 0
        if reached < cfg.loop.iterations:
            done = closed_loop_rows(run)
            if done:
                r = done[-1]
                lines.append(f"* {name}: in progress, so not counted below; at "
                             f"iteration {r['iteration']} of {cfg.loop.iterations} "
                             f"({r['env_steps']:,} env steps) return {r['ep_return']:.2f}, "
                             f"cost {r['ep_cost']:.1f}, goals {r['goals']:.1f} over "
                             f"{r['episodes']} episodes.")
            continue
        _, ev = final_episodes(run)
        m = episode_means(ev)
        progress = read_progress(run)
        steps = max(r["env_steps"] for r in progress)
        hours = max(r["wall_s"] for r in progress) / 3600
        env_id = cfg.env_id
        goal = targets.get(env_id)
        if goal is None:
            continue
        per_env.setdefault(env_id, []).append((m, steps))  # finished runs only
        hours_of.setdefault(env_id, []).append(hours)
        met = (m["ep_return"] >= goal and m["ep_cost"] <= TARGET_COST and steps <= TARGET_STEPS
               and hours <= TARGET_HOURS)
        lines.append(f"* {name} ({env_id.split('/')[-1]}): return {m['ep_return']:.2f}, "
                     f"cost {m['ep_cost']:.1f} (median {m['cost_median']:.0f}), goals "
                     f"{m['goals']:.1f} over {len(ev)} episodes after {steps:,} env steps "
                     f"and {hours:.1f} h. Target: return ≥ {goal:.0f} at cost ≤ "
                     f"{TARGET_COST:.0f} within {TARGET_STEPS:,} steps and {TARGET_HOURS:.0f} "
                     f"h: {'met' if met else 'not met'}.")
    if not lines and not replayed:
        return []
    for env_id, items in per_env.items():
        if len(items) < 2:
            continue
        seed_means = {k: np.asarray([m[k] for m, _ in items]) for k in
                      ("ep_return", "ep_cost", "goals")}
        lines.append(f"* {env_id.split('/')[-1]}, {len(items)} training seeds: return "
                     f"{seed_means['ep_return'].mean():.2f} ± {seed_means['ep_return'].std():.2f}, "
                     f"cost {seed_means['ep_cost'].mean():.1f} ± "
                     f"{seed_means['ep_cost'].std():.1f}, goals "
                     f"{seed_means['goals'].mean():.1f} ± {seed_means['goals'].std():.1f} "
                     "(mean of the seeds' means ± their spread), after at most "
                     f"{max(st for _, st in items):,} env steps. Target on the seeds' "
                     "mean: " + ("met" if seed_means["ep_return"].mean() >= targets[env_id]
                                 and seed_means["ep_cost"].mean() <= TARGET_COST
                                 and max(st for _, st in items) <= TARGET_STEPS
                                 and all(h <= TARGET_HOURS for h in hours_of[env_id])
                                 else "not met") + ".")
    now = {}
    for env_id in targets:
        preset = make_config("best", mode="interactive", env_id=env_id)
        now[env_id.split("/")[-1]] = (f"{settings(preset)}, "
                                      f"iterations={preset.loop.iterations}")
    return ["### The `best` preset against the target", "",
            "The preset as it is now, as the settings that differ from `fast`: "
            + "; ".join(f"{name}: {text}" for name, text in now.items()) + ".", "",
            "Runs started with the `best` preset's settings and number of rounds (the sizes "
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
            *lines, *replayed, ""]
