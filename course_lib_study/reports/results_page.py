"""docs/results.md from saved run folders, without rerunning anything.

The page is generated: its table, ratios and figures come from the runs in ``runs_dir``
(``car_<planner>_s<seed>``, ``car_rs_alg3_s<seed>``, ``trpo_s<seed>`` and
``lr_sweep.json``; the study's under ``study/``, `course_lib_study.reports.study_page`),
and it records the commit and the commands that made them. Beside the study's runs it
writes ``study/targets.json``: the presets against the target as data (`page_targets`).
`collect` copies the small files of finished runs (config, progress, curves, summary; not
checkpoints) into docs/runs/. ``python -m course_lib_study page`` (`course_lib_study.reports.cli`) runs it.
"""

from __future__ import annotations

import difflib
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

from course_lib.mpc.plots import plot_learning_curves
from course_lib.mpc.runfolder import atomic_write_json, atomic_write_text
from course_lib_study.reports.results import (
    fig_lr_sweep,
    fig_mpc_vs_trpo,
    fig_trpo,
    final_eval,
    load_json,
    random_episodes,
    results_table,
    save_figure,
    steps_to_reach,
    trpo_window,
)
from course_lib_study.reports.runs import flat_settings, run_config
from course_lib_study.reports.study_page import study_section, study_targets

PLANNER_NAMES = {"rs": "MPC-RS", "cem": "MPC-CEM", "rce": "MPC robust CEM"}
KEEP = ("config.json", "progress.csv", "summary.json", "evaluation.json", "fork.json",
        "versions.json")
# The sweep files that made the page's runs (`python -m course_lib sweep`), quoted at its end.
SCRIPTS = Path(__file__).resolve().parents[2] / "sweeps"
COMMAND_SCRIPTS = ("results.toml", "study.toml")
# The line of the page that names the commit it was built at (the one line that may
# differ between two builds of the same runs).
COMMIT_MARK = "at commit `"
# The presets against the target as data, beside the study's runs (RUNS/study/).
TARGETS = "targets.json"


def collect(src_root, dst_root) -> list[Path]:
    """Copy every run's small files from ``src_root`` into ``dst_root`` (same names)."""
    src_root, dst_root = Path(src_root), Path(dst_root)
    copied = []
    for run in sorted(p for p in src_root.iterdir() if (p / "progress.csv").exists()):
        dst = dst_root / run.name
        dst.mkdir(parents=True, exist_ok=True)
        for name in KEEP:
            if (run / name).exists():
                shutil.copy2(run / name, dst / name)
        if (run / "curves").is_dir():
            shutil.copytree(run / "curves", dst / "curves", dirs_exist_ok=True)
        copied.append(dst)
    for extra in [*src_root.glob("*.json"), *src_root.glob("*.jsonl"), *src_root.glob("*.md")]:
        shutil.copy2(extra, dst_root / extra.name)
    return copied


def _runs(root: Path, pattern: str) -> list[Path]:
    rx = re.compile(pattern)
    return sorted(p for p in root.iterdir()
                  if p.is_dir() and rx.fullmatch(p.name) and (p / "progress.csv").exists())


def _probes(root: Path) -> list[Path]:
    """The finished probe runs beside the page's (the study section reads them too)."""
    return [r for r in _runs(root, r"probe_.+") if (r / "summary.json").exists()]


def _commit(where: Path) -> str:
    """The short commit of the repository that holds ``where`` ("unknown" outside one)."""
    while not where.exists():
        where = where.parent
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True, cwd=where).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def page_commands(scripts_dir=SCRIPTS) -> str:
    """The sweep files that made the page's runs (quoted at its end)."""
    scripts = Path(scripts_dir)
    return "\n".join((scripts / name).read_text() for name in COMMAND_SCRIPTS
                     if (scripts / name).exists())


def build_page(runs_dir, out_md, figures_dir, commands: str = "") -> Path:
    """Write the results page from the runs in ``runs_dir``, and the study's targets.json
    where there is a study (`page_targets`); returns the page's path."""
    out_md = Path(out_md)
    text = page_text(runs_dir, out_md, figures_dir, commands)
    targets = page_targets(runs_dir)
    atomic_write_text(out_md, text)
    if targets is not None:
        atomic_write_json(*targets)
    return out_md


def page_targets(runs_dir) -> tuple[Path, dict] | None:
    """RUNS/study/targets.json's path and content: one row per preset and env against the
    target (`course_lib_study.reports.target.target_rows`) from the runs the page's study
    section reads; None when ``runs_dir`` has no study folder."""
    root = Path(runs_dir)
    if not (root / "study").is_dir():
        return None
    rows = study_targets(root / "study", baseline_runs=_probes(root))
    return root / "study" / TARGETS, {
        "about": "The presets against the study's target, from the committed runs; "
                 "written by python -m course_lib_study page (do not edit).",
        "rows": rows}


def targets_differences(runs_dir) -> list[str]:
    """A unified diff of the committed targets.json against what the runs give (empty
    when they agree or there is no study)."""
    found = page_targets(runs_dir)
    if found is None:
        return []
    path, new = found
    old = path.read_text() if path.exists() else ""
    try:
        same = json.loads(old) == json.loads(json.dumps(new))
    except json.JSONDecodeError:
        same = False
    return [] if same else list(difflib.unified_diff(
        old.splitlines(), json.dumps(new, indent=2, sort_keys=True).splitlines(), str(path),
        "rebuilt", lineterm=""))


def page_text(runs_dir, page, figures_dir, commands: str = "", *,
              save_figures_in=None) -> str:
    """The results page for the path ``page`` (links are relative to its folder), from
    the runs in ``runs_dir``, its figures saved in ``figures_dir`` (or, to check a page
    without touching its figures, in ``save_figures_in`` under the same names)."""
    root, out_md, figs = Path(runs_dir), Path(page), Path(figures_dir)
    saved = Path(save_figures_in) if save_figures_in is not None else figs
    methods = {label: _runs(root, rf"car_{key}_s\d+") for key, label in PLANNER_NAMES.items()}
    methods["MPC-RS, thesis preset"] = _runs(root, r"car_thesis_rs_s\d+")
    # Only finished runs (summary.json is written last): a run in progress would enter the
    # table at whatever iteration it has reached.
    methods = {k: [r for r in v if (r / "summary.json").exists() and _has_eval(r)]
               for k, v in methods.items()}
    all_mpc = [r for runs in methods.values() for r in runs]
    trpo = _runs(root, r"trpo_s\d+")
    alg3 = _runs(root, r"car_rs_alg3_s\d+")

    def rel(p) -> str:  # a path as the page links it
        return Path(os.path.relpath(Path(p).resolve(), out_md.parent.resolve())).as_posix()

    def figure(fig, name) -> str:
        save_figure(fig, saved / name)
        return rel(figs / name)

    parts = ["# Results: MPC with a learned model against TRPO on SafeCarGoal1 (thesis 3.5)",
             "",
             f"Generated by `python -m course_lib_study page` from the runs in "
             f"`docs/{rel(root)}/` {COMMIT_MARK}{_commit(out_md.parent)}`. Nothing here is "
             "typed in by hand: rerun the commands below and rebuild to check it.", ""]
    parts += ["## Final evaluation", "",
              "MPC rows: mean ± standard deviation over seeds of each seed's mean over its last "
              "iteration's 1000-step evaluation episodes (the loop's own, plus those of "
              "`course_lib evaluate` on the final model where it was run; finished runs "
              "only). Random actions: "
              "mean ± standard deviation over every random-action episode of those runs' first "
              "iteration. Env steps: what each run collected (evaluation episodes not counted).",
              "",
              results_table(methods, random_runs=all_mpc), ""]
    parts += _target_lines(methods, all_mpc)
    probes = _probes(root)
    if probes:
        parts += ["### Probes beyond the presets (the study's levers; single seeds)", "",
                  _probe_table(probes), ""]
    if trpo:
        t = trpo_window(trpo[0])
        parts += [f"TRPO (unconstrained, seed 0): over its last {t['episodes']} episodes, at "
                  f"{t['env_steps']:,} env steps: return {t['ep_return']:.2f}, cost "
                  f"{t['ep_cost']:.2f}, goals {t['goals']:.2f} per episode.", ""]
        parts += _efficiency(methods, trpo[0])
    parts += _figures(methods, trpo, alg3, root, figure)
    parts += ["## How each source's setting differs", "",
              "* The thesis: Safety Gym CarGoal1 on MuJoCo 2.0, its 89-entry state, 3 x 500 network, "
              "200 episodes per iteration, 50 evaluation episodes. Here: the course's re-creation "
              "(72-entry observation), the `fast` preset's 3 x 200 network and small budgets "
              "(see the commands), and a handful of evaluation episodes, so the spread is large.",
              "* OmniSafe's model-based numbers come after 1e6 steps with an ensemble of 5, action "
              "repeat 5 and a cost computed from hand-picked hazard coordinates; its TRPO after "
              "1e7 steps (docs/goal1.md, \"Reference numbers\"). Ours learn the cost from the lidar observation.", ""]
    parts += study_section(root / "study", baseline_runs=probes)
    if commands:
        parts += ["## Commands that made the runs", "", "```toml", commands.strip(), "```", ""]
    return "\n".join(parts) + "\n"


PROBE_KEYS = ("action_repeat", "planner", "horizon", "samples", "cem_iterations", "elites",
              "cost_head", "cost_pos_weight", "random_episodes", "iterations")


def _probe_table(runs) -> str:
    lines = ["| run | settings | env steps | return | cost | goals | episodes |",
             "|---|---|---|---|---|---|---|"]
    for run in runs:
        cfg = flat_settings(run_config(run))
        settings = ", ".join(f"{k}={cfg[k]}" for k in PROBE_KEYS)
        f = final_eval(run)
        lines.append(f"| {run.name} | {settings} | {f['env_steps']:,} | {f['ep_return']:.2f} | "
                     f"{f['ep_cost']:.2f} | {f['goals']:.2f} | {f['episodes']} |")
    return "\n".join(lines)


def _target_lines(methods, all_mpc) -> list[str]:
    """The fast preset's target (at least 2 goals per episode at no more than half the
    random actions' cost), checked against the table, and what the thesis-preset row is."""
    out = []
    rs = methods.get("MPC-RS") or []
    rnd = [r for run in all_mpc for r in random_episodes(run)]
    if rs and rnd:
        goals = float(np.mean([final_eval(r)["goals"] for r in rs]))
        cost = float(np.mean([final_eval(r)["ep_cost"] for r in rs]))
        rnd_cost = float(np.mean([r["ep_cost"] for r in rnd]))
        met = goals >= 2 and cost <= rnd_cost / 2
        out += [f"Target for MPC-RS with the fast preset (at least 2 goals per episode and at most "
                f"half the random cost, {rnd_cost / 2:.1f}): {'met' if met else 'not met'}; it "
                f"reaches {goals:.2f} goals at cost {cost:.1f}.", ""]
    for run in methods.get("MPC-RS, thesis preset") or []:
        cfg = run_config(run)
        f = final_eval(run)
        out += [f"The thesis-preset row ({run.name}) is {cfg.loop.iterations} iteration(s) of "
                f"{cfg.loop.random_episodes} random episodes and a "
                f"{'x'.join(map(str, cfg.model.hidden_sizes))} network trained for "
                f"{cfg.model.epochs} epochs, evaluated over {f['episodes']} episodes.", ""]
    return out


def _has_eval(run: Path) -> bool:
    try:
        final_eval(run)
        return True
    except ValueError:
        return False


def _efficiency(methods, trpo_run) -> list[str]:
    rs = methods.get("MPC-RS") or []
    if not rs:
        return []
    finals = [final_eval(r) for r in rs]
    target = sum(f["ep_return"] for f in finals) / len(finals)
    reached = steps_to_reach(trpo_run, "ep_return", target)
    mpc_steps = max(f["env_steps"] for f in finals)
    if reached is None:
        text = (f"TRPO never reached MPC-RS's mean return ({target:.2f}) in its "
                f"{trpo_window(trpo_run)['env_steps']:,} steps.")
    else:
        text = (f"Sample efficiency: TRPO's running mean return first reached MPC-RS's final "
                f"mean ({target:.2f}) after {reached:,} env steps; MPC-RS used {mpc_steps:,} "
                f"(ratio {reached / mpc_steps:.1f}; the thesis reports about 10).")
    return [text, ""]


def _figures(methods, trpo, alg3, root: Path, figure) -> list[str]:
    """The figures' part of the page; ``figure(fig, name)`` saves one and gives its link."""
    out = ["## Figures", ""]
    if trpo:
        link = figure(fig_trpo(trpo[0]), "fig21_22_trpo.png")
        out += ["Fig. 21-22: TRPO's return and cost against env steps.", "", f"![]({link})", ""]
    if alg3:
        link = figure(plot_learning_curves(alg3[0], "Without the replay buffer (Algorithm 3)"),
                      "fig23_no_replay_buffer.png")
        out += ["Fig. 23: loss curves without the replay buffer: each iteration trains on the "
                "newest data only.", "", f"![]({link})", ""]
    rs = methods.get("MPC-RS") or []
    if rs:
        link = figure(plot_learning_curves(rs[0], "With the replay buffer (Algorithm 4)"),
                      "fig26_replay_buffer.png")
        out += ["Fig. 26: loss curves with the replay buffer.", "", f"![]({link})", ""]
    if (root / "lr_sweep.json").exists():
        curves = {float(k): v for k, v in load_json(root / "lr_sweep.json")["curves"].items()}
        link = figure(fig_lr_sweep(curves), "fig24_25_lr_sweep.png")
        out += ["Fig. 24-25: the same network and data at several learning rates.", "",
                f"![]({link})", ""]
    if rs:
        link = figure(fig_mpc_vs_trpo(rs[0], trpo[0] if trpo else None,
                                      title="MPC-RS: return and cost over episodes"),
                      "fig27_28_mpc_rs.png")
        out += ["Fig. 27-28: MPC-RS return and cost over episodes; dashed: TRPO at convergence.",
                "", f"![]({link})", ""]
    return out


def page_differences(page, text: str) -> list[str]:
    """A unified diff of the page ``page`` against ``text``, less the line that names the
    commit (empty when they agree)."""
    def lines(t):
        return [x for x in t.splitlines() if COMMIT_MARK not in x]

    old = Path(page).read_text() if Path(page).exists() else ""
    return list(difflib.unified_diff(lines(old), lines(text), str(page), "rebuilt",
                                     lineterm=""))


__all__ = ["build_page", "collect", "page_commands", "page_differences", "page_targets",
           "page_text", "random_episodes", "targets_differences"]
