"""The study page's closed-loop tables: every run's evaluated iterations, its random
phase, and each fork set against its source on the same episode seeds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from course_lib.mpc.runfolder import read_progress
from course_lib_study.config import make_config
from course_lib_study.reports.runs import (
    episode_means,
    flat_settings,
    fork_record,
    format_means,
    run_config,
    settings_text,
)

# The settings a row names when they differ from the ``fast`` preset's.
SHOWN = ("action_repeat", "obs_nearest", "random_hold", "planner", "horizon", "samples",
         "cem_iterations", "elites", "cost_head", "cost_pos_weight", "separate_reward",
         "separate_cost", "cost_input", "cost_features", "cost_rotations", "cost_margin",
         "cost_lookahead", "onpolicy_repeat", "cost_penalty", "objective", "cost_threshold",
         "shield", "ensemble_size", "disagreement_penalty", "value_weight",
         "cost_to_go_weight", "return_mode", "keep_elites", "noise_beta", "replan_every",
         "test_split", "epochs", "cost_source", "lidar_margin", "reward_source", "pair_net",
         "lidar_heading", "lidar_decode", "lidar_memory", "lidar_graded", "route_clearance",
         "random_episodes", "episodes_per_iteration")


def settings(config, against=None) -> str:
    """The study's settings of a run (a config, or its config.json dict of any form)
    that differ from ``against`` (default: the ``fast`` preset), as k=v."""
    ref = flat_settings(against or make_config("fast", mode="interactive"))
    full = flat_settings(config)
    return ", ".join(f"{k}={full[k]}" for k in SHOWN if full[k] != ref[k])


def closed_loop_rows(run) -> list[dict]:
    """One row per evaluated iteration: env steps so far and the eval means (iterations
    whose evaluation was cut off by a stop are left out)."""
    rows = read_progress(run)
    config = run_config(run)
    want = config.loop.eval_episodes
    out = []
    for it in sorted({r["iteration"] for r in rows if r["phase"] == "eval"}):
        ev = [r for r in rows if r["phase"] == "eval" and r["iteration"] == it]
        if len(ev) < want:
            continue
        row = {"iteration": it, "env_steps": int(max(r["env_steps"] for r in ev)),
               "episodes": len(ev), **episode_means(ev)}
        # the next round's MPC episodes were driven by this iteration's model too: with
        # them, each model is measured on 35 episodes instead of 10
        nxt = [r for r in rows if r["phase"] == "mpc" and r["iteration"] == it + 1]
        if nxt and len(nxt) >= config.loop.episodes_per_iteration:
            row["next_mpc"] = {"episodes": len(nxt), **episode_means(nxt)}
        out.append(row)
    return out


def closed_loop_table(runs: list[Path]) -> list[str]:
    lines = ["| run | settings (beyond `fast`) | iteration | env steps | episodes | return | "
             "cost | goals | the next round's MPC episodes, same model: n, return / cost "
             "(median) |", "|---|---|---|---|---|---|---|---|---|"]
    for run in runs:
        start, label0, text0 = 0, run.name, settings(run_config(run))
        record = fork_record(run)
        if record is not None:  # only what follows the fork; the rest is the source's
            start = record["iteration"]
            label0 = (f"{run.name}: `{Path(record['source']).name}` after iteration {start}, "
                      "then")
            text0 = (settings_text(record["changes"]) if record["changes"]
                     else "unchanged (more rounds)")
        # a fork's first row is the shared model at the fork, whose next round is the fork's
        for i, row in enumerate(r for r in closed_loop_rows(run) if r["iteration"] >= start):
            label = label0 if i == 0 else ""
            text = text0 if i == 0 else ""
            if start and row["iteration"] == start:
                text += (" (this row's model is refitted in the new shape and evaluated on "
                         "the source's episode seeds)" if record.get("refit") else
                         " (this row's evaluation is the source's)")
            nxt = row.get("next_mpc")
            more = (f"{nxt['episodes']}: {nxt['ep_return']:.2f} / {nxt['ep_cost']:.1f} "
                    f"({nxt['cost_median']:.0f})" if nxt else "")
            lines.append(f"| {label} | {text} | {row['iteration']} | {row['env_steps']:,} | "
                         f"{row['episodes']} | {format_means(row)} | {more} |")
        final = run / "evaluation.json"
        if final.exists():
            ev = json.loads(final.read_text())
            row = {"episodes": len(ev["episodes"]), **episode_means(ev["episodes"])}
            lines.append(f"| | final model, separate evaluation | {ev['iteration']} | | "
                         f"{row['episodes']} | {format_means(row)} | |")
    return lines


def random_phase_lines(runs: list[Path]) -> list[str]:
    """What the random phase of each run cost: exploration with the actions held or not,
    shielded or not (thesis 1.6). Forks are left out: they share their source's."""
    lines = []
    for run in runs:
        rows = [r for r in read_progress(run) if r["phase"] == "random"]
        if fork_record(run) is not None or not rows:
            continue
        study = run_config(run).study
        m = episode_means(rows)
        lines.append(f"| {run.name} | {study.random_hold} | {study.shield}"
                     f" | {len(rows)} | {sum(r['ep_steps'] for r in rows):,} | "
                     f"{m['ep_return']:.2f} ± {m['ep_return_std']:.2f} | {m['ep_cost']:.1f} ± "
                     f"{m['ep_cost_std']:.1f} (median {m['cost_median']:.0f}) |")
    if not lines:
        return []
    return ["### Exploration: what the random phase cost", "",
            "Every run's first data, per 1000-step episode of random actions: drawn afresh "
            "each decision (`random_hold=1`, the thesis) or held for several, and with or "
            "without the shield of thesis 1.6 (`shield=random`: the simulator looks ahead and "
            "only safe actions pass).", "",
            "| run | random_hold | shield | episodes | env steps | return | cost (median) |",
            "|---|---|---|---|---|---|---|", *lines, ""]


def paired_rows(fork_run: Path, source_run: Path) -> list[dict]:
    """A fork against its source on the same episode seeds, one row per model from the
    fork's iteration on: that model's evaluation episodes and the next round's MPC
    episodes (which it drove), each paired with the source's episode of the same
    iteration, phase and index. The forked iteration's own evaluation counts only after a
    refit (otherwise both runs share it). Differences are fork minus source."""
    record = fork_record(fork_run)
    start = record["iteration"]
    rows = {name: read_progress(run) for name, run in (("fork", fork_run),
                                                        ("source", source_run))}

    def episodes(name, iteration, phase):
        return [r for r in rows[name] if r["iteration"] == iteration and r["phase"] == phase]

    out = []
    for it in sorted({r["iteration"] for r in rows["fork"] if r["iteration"] >= start}):
        pairs = []
        for iteration, phase in ((it, "eval"), (it + 1, "mpc")):
            if iteration == start and not record.get("refit"):
                continue
            mine, theirs = episodes("fork", iteration, phase), episodes("source", iteration,
                                                                         phase)
            pairs += list(zip(mine, theirs, strict=False))  # the fork may be cut short
        if not pairs:
            continue
        row = {"iteration": it, "episodes": len(pairs)}
        for key in ("ep_return", "ep_cost"):
            a = np.asarray([p[0][key] for p in pairs], dtype=np.float64)
            b = np.asarray([p[1][key] for p in pairs], dtype=np.float64)
            d = a - b
            row[key] = (float(a.mean()), float(b.mean()), float(d.mean()),
                        float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else float("nan"))
        out.append(row)
    return out


def paired_lines(runs: list[Path]) -> list[str]:
    by_name = {r.name: r for r in runs}
    lines = []
    for run in runs:
        record = fork_record(run)
        if record is None or not record["changes"]:
            continue
        source = by_name.get(Path(record["source"]).name)
        if source is None:
            continue
        for i, row in enumerate(paired_rows(run, source)):
            r, c = row["ep_return"], row["ep_cost"]
            lines.append(f"| {run.name if i == 0 else ''} | "
                         f"{settings_text(record['changes']) if i == 0 else ''} | "
                         f"{row['iteration']} | {row['episodes']} | {r[0]:.2f} / {c[0]:.1f} | "
                         f"{r[1]:.2f} / {c[1]:.1f} | {r[2]:+.2f} ± {r[3]:.2f} | "
                         f"{c[2]:+.1f} ± {c[3]:.1f} |")
    if not lines:
        return []
    return ["### Paired forks: each change against its source", "",
            "A fork and its source play the same episode seeds, so each fork's model is "
            "compared episode by episode with the source's model of the same iteration: "
            "in its evaluation episodes and in the next round's MPC episodes, which it "
            "drove (the forked iteration's own evaluation only where the fork refitted "
            "the model). The differences are the fork's minus the source's, ± their "
            "standard error over the pairs.", "",
            "| fork | change | model of iteration | paired episodes | fork: return / cost | "
            "source: return / cost | return difference | cost difference |",
            "|---|---|---|---|---|---|---|---|", *lines, ""]
