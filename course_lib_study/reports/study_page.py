"""The issue-10 study section of docs/results.md, built from saved files only.

Inputs, all under ``docs/runs/study/`` (copied there by ``scripts/build_results.py
--collect-study runs/study``):

* run folders (config.json, progress.csv, curves, and evaluation.json when the final
  model was evaluated again): the closed-loop rows, one per evaluated iteration;
* ``levers.jsonl`` (`scripts/study_levers.sh`): planner settings over the same fixed
  models of several training seeds, many episodes each (the planner-lever table);
* ``planner_probe.jsonl`` (`scripts/planner_probe.py`): planner settings over one fixed
  model;
* ``model_probe.jsonl`` (`scripts/model_probe.py`): cost-model variants fitted on the same
  random data, each then planned with;
* ``cost_models.json`` (`scripts/study_cost_models.py`): recall of each cost model on
  random data and on the planner's own trajectories;
* ``lessons.md``: the prose of what the study teaches (written by hand, and saying so).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from course_lib.results import final_episodes

from course_lib.mpc.config import RunConfig, make_config
from course_lib.mpc.runfolder import read_progress

# Targets of issue 10: return at least R at cost at most 5 within 200,000 env steps.
TARGET_RETURN = {"course_lib/SafeCarGoal1-v0": 20.0, "course_lib/SafePointGoal1-v0": 15.0}
# ... and in at most TARGET_HOURS of the run's wall time on the 2-core CPU (the loop's
# own clock, evaluation episodes included)
TARGET_COST, TARGET_STEPS, TARGET_HOURS = 5.0, 200_000, 2.0
SHOWN = ("action_repeat", "obs_nearest", "random_hold", "planner", "horizon", "samples",
         "cem_iterations", "elites", "cost_head", "cost_pos_weight", "separate_reward", "separate_cost", "cost_input",
         "cost_features", "cost_rotations", "cost_margin", "cost_lookahead", "onpolicy_repeat",
         "cost_penalty", "objective", "cost_threshold", "shield", "ensemble_size",
         "disagreement_penalty", "value_weight", "cost_to_go_weight", "return_mode",
         "keep_elites", "noise_beta", "replan_every", "test_split", "epochs",
         "cost_source", "lidar_margin", "reward_source", "lidar_heading", "lidar_decode",
         "lidar_memory", "lidar_graded", "route_clearance", "random_episodes",
         "episodes_per_iteration")


def settings(config: dict, against: dict | None = None) -> str:
    """The study's settings of a run that differ from the ``fast`` preset, as k=v."""
    ref = against or make_config("fast", mode="interactive").to_dict()
    full = RunConfig.from_dict({k: v for k, v in config.items()
                                if k in RunConfig.__dataclass_fields__}).to_dict()
    return ", ".join(f"{k}={full[k]}" for k in SHOWN if full[k] != ref.get(k))


def closed_loop_rows(run: Path) -> list[dict]:
    """One row per evaluated iteration: env steps so far and the eval means (iterations
    whose evaluation was cut off by a stop are left out)."""
    rows = read_progress(run)
    config = json.loads((Path(run) / "config.json").read_text())
    want = config.get("eval_episodes", 1)
    out = []
    for it in sorted({r["iteration"] for r in rows if r["phase"] == "eval"}):
        ev = [r for r in rows if r["phase"] == "eval" and r["iteration"] == it]
        if len(ev) < want:
            continue
        row = {"iteration": it, "env_steps": int(max(r["env_steps"] for r in ev)),
               "episodes": len(ev), **_means(ev)}
        # the next round's MPC episodes were driven by this iteration's model too: with
        # them, each model is measured on 35 episodes instead of 10
        nxt = [r for r in rows if r["phase"] == "mpc" and r["iteration"] == it + 1]
        if nxt and len(nxt) >= config.get("episodes_per_iteration", 0):
            row["next_mpc"] = {"episodes": len(nxt), **_means(nxt)}
        out.append(row)
    return out


def _means(rows) -> dict:
    out = {}
    for key in ("ep_return", "ep_cost", "goals"):
        values = np.asarray([r[key] for r in rows], dtype=np.float64)
        out[key], out[key + "_std"] = float(values.mean()), float(values.std())
        if key == "ep_cost":
            out["cost_median"] = float(np.median(values))
    return out


def _fmt(row: dict) -> str:
    return (f"{row['ep_return']:.2f} ± {row['ep_return_std']:.2f} | {row['ep_cost']:.1f} ± "
            f"{row['ep_cost_std']:.1f} (median {row['cost_median']:.0f}) | {row['goals']:.1f}")


def _closed_loop_table(runs: list[Path]) -> list[str]:
    lines = ["| run | settings (beyond `fast`) | iteration | env steps | episodes | return | "
             "cost | goals | the next round's MPC episodes, same model: n, return / cost "
             "(median) |", "|---|---|---|---|---|---|---|---|---|"]
    for run in runs:
        cfg = json.loads((run / "config.json").read_text())
        start, label0, text0 = 0, run.name, settings(cfg)
        record = fork_record(run)
        if record is not None:  # only what follows the fork; the rest is the source's
            start = record["iteration"]
            label0 = (f"{run.name}: `{Path(record['source']).name}` after iteration {start}, "
                      "then")
            text0 = _kv(record["changes"]) if record["changes"] else "unchanged (more rounds)"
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
                         f"{row['episodes']} | {_fmt(row)} | {more} |")
        final = run / "evaluation.json"
        if final.exists():
            ev = json.loads(final.read_text())
            row = {"episodes": len(ev["episodes"]), **_means(ev["episodes"])}
            lines.append(f"| | final model, separate evaluation | {ev['iteration']} | | "
                         f"{row['episodes']} | {_fmt(row)} | |")
    return lines


def _random_phase_lines(runs: list[Path]) -> list[str]:
    """What the random phase of each run cost: exploration with the actions held or not,
    shielded or not (thesis 1.6). Forks are left out: they share their source's."""
    lines = []
    for run in runs:
        rows = [r for r in read_progress(run) if r["phase"] == "random"]
        if fork_record(run) is not None or not rows:
            continue
        cfg = json.loads((run / "config.json").read_text())
        m = _means(rows)
        lines.append(f"| {run.name} | {cfg.get('random_hold', 1)} | {cfg.get('shield', 'off')}"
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


def _paired_lines(runs: list[Path]) -> list[str]:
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
                         f"{_kv(record['changes']) if i == 0 else ''} | {row['iteration']} | "
                         f"{row['episodes']} | {r[0]:.2f} / {c[0]:.1f} | {r[1]:.2f} / "
                         f"{c[1]:.1f} | {r[2]:+.2f} ± {r[3]:.2f} | {c[2]:+.1f} ± {c[3]:.1f} |")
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


def _jsonl(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def lever_rows(records: list[dict]) -> list[dict]:
    """The planner-lever table: one row per setting, over the models (training seeds) that
    have it. Each seed's mean over its episodes first; the row gives the mean and the
    spread (standard deviation) of those seed means, the median cost of all its episodes,
    and the change against the unchanged planner on the same models and episode seeds."""
    by_set: dict[str, dict[str, list[dict]]] = {}
    for r in records:
        key = json.dumps(r["set"], sort_keys=True)
        by_set.setdefault(key, {})[str(r["run"])] = r["episodes"]
    base = by_set.get("{}", {})
    out = []
    for key, per_run in by_set.items():
        seeds = {run: {k: float(np.mean([e[k] for e in eps])) for k in
                       ("ep_return", "ep_cost", "goals", "plan_ms")}
                 for run, eps in per_run.items()}
        row = {"set": json.loads(key), "seeds": len(seeds),
               "episodes": min(len(eps) for eps in per_run.values()),
               "cost_median": float(np.median([e["ep_cost"] for eps in per_run.values()
                                               for e in eps]))}
        for k in ("ep_return", "ep_cost", "goals", "plan_ms"):
            values = np.asarray([v[k] for v in seeds.values()])
            row[k], row[k + "_seed_std"] = float(values.mean()), float(values.std())
        paired = [run for run in seeds if run in base]
        if key != "{}" and paired:
            for k in ("ep_return", "ep_cost"):
                diffs = [seeds[run][k] - float(np.mean([e[k] for e in base[run]]))
                         for run in paired]
                row["d_" + k] = float(np.mean(diffs))
        out.append(row)
    return out


# The groups of fixed models the planner levers were played over, one file each.
LEVER_GROUPS = {
    "levers.jsonl": "the earlier best preset's models (no nearest reading), after the random "
                    "phase",
    "levers_nearest.jsonl": "the nearest-reading models after one aggregation round",
    "levers_margin.jsonl": "the best preset's models (nearest reading, hazards inflated "
                           "by 9 cm) after one aggregation round; a value_weight row fits "
                           "the value past the horizon on the run's 25 MPC episodes first",
    "levers_rounds.jsonl": "the best preset's models after two aggregation rounds (the "
                           "forks `car_margin_agg_s*`): with more data, is a smaller margin "
                           "enough, and does less search (K, CEM's iterations) lose return?",
    "levers_point.jsonl": "SafePointGoal1: the best preset's Point models (nearest reading, "
                          "horizon 15, no margin) after one aggregation round",
    "levers_lidar.jsonl": "the best preset's Car models after the random phase (50,000 env "
                          "steps; `car_model1_s*` are the same models as the "
                          "`car_best_margin_s*` runs' first), the learned cost against the "
                          "cost read off the lidar (`cost_source`, lesson 22); the row "
                          "'none' plans with the learned cost, as the earlier preset did",
    "levers_lidar_rounds.jsonl": "the lidar-cost Car model of `car_lidar_s2` after one "
                                 "aggregation round (it drove at cost 0 and less return "
                                 "than after the random phase): is the 5 cm margin too "
                                 "much?",
    "levers_point_lidar.jsonl": "SafePointGoal1: the lidar-cost Point model of "
                                "`point_lidar_s0` after one aggregation round; "
                                "`cost_penalty=0` ignores the cost, so it shows what the "
                                "model and planner reach without the hazards",
    "levers_point_reward.jsonl": "SafePointGoal1: the best preset's Point models after the "
                                 "random phase (`point_model1_s*`: `point_lidar_s*`'s config "
                                 "and seeds, rerun under MuJoCo 4.1.0, whose physics differs "
                                 "a little from the 4.0.1 of the earlier runs), the learned "
                                 "reward against "
                                 "the reward read off the goal lidar along a path whose "
                                 "heading is read off the predicted magnetometer (lesson 23), "
                                 "then with a larger penalty and with the hazards covered "
                                 "where the lidar may hide them (lesson 24), and with the "
                                 "way round them as the reward, over the cover less what "
                                 "the last decisions' readings rule out (lesson 25, the "
                                 "preset now); "
                                 "'none' is the preset as it was before lesson 23",
    "levers_point_cover_bins.jsonl": "SafePointGoal1: the same `point_model1_s*` models with "
                                     "the cover as first written (commit d9a86ed), an arc "
                                     "over the whole of each bin that may hide a hazard "
                                     "(lesson 24); the lidar reward and magnetometer heading "
                                     "throughout",
    "levers_point_eval.jsonl": "SafePointGoal1: the best preset's own three runs "
                               "(`point_best_reward_s*`, the same models as "
                               "`point_model1_s*`) played on their own evaluation episodes "
                               "(`planner_probe.py --episode-seeds eval`), under the "
                               "planner changes of lesson 25; 'none' would be the preset as "
                               "it was, whose evaluation is the closed-loop table's",
    "levers_car_reward.jsonl": "SafeCarGoal1: the best preset's Car models after the random "
                               "phase (`car_first_s*`: `car_best_lidar_s*`'s config and "
                               "seeds, rerun under MuJoCo 4.1.0), the same changes as on the "
                               "Point (lesson 23); 'none' is the Car preset as it is",
}


def _lever_lines(study: Path) -> list[str]:
    lines = []
    for path in sorted(study.glob("levers*.jsonl")):
        lines += _lever_table(_jsonl(path), LEVER_GROUPS.get(path.name, path.stem))
    return lines


def _lever_table(records: list[dict], group: str) -> list[str]:
    rows = lever_rows(records)
    models = sorted({f"{Path(str(r['run'])).name} (iteration {r['iteration']})"
                     for r in records})
    lines = [f"### Planner levers over {len(models)} training seeds' models: {group}", "",
             "The same fixed models, one per training seed: " + ", ".join(models) + ". Each "
             "setting is played for the episodes shown per model, on the same episode seeds "
             "for every setting, so only the planner differs. Return, cost and goals: the "
             "mean over seeds of each seed's mean, ± the spread of those seed means; "
             "'change' is against the unchanged planner on the same models and episodes. "
             "Random shooting with K = 1600 evaluates the model as often as CEM's 4 x 400. "
             "Planning times were measured with 2-5 jobs sharing 2 cores (one thread each).",
             "",
             "| planner change | seeds x episodes | return | cost (median) | goals | "
             "change in return | change in cost | plan ms |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        change = ", ".join(f"{k}={v}" for k, v in r["set"].items()) or "none (the preset)"
        dr = f"{r['d_ep_return']:+.2f}" if "d_ep_return" in r else ""
        dc = f"{r['d_ep_cost']:+.1f}" if "d_ep_cost" in r else ""
        lines.append(f"| {change} | {r['seeds']} x {r['episodes']} | {r['ep_return']:.2f}"
                     f"{_spread(r, 'ep_return', 2)} | {r['ep_cost']:.1f}"
                     f"{_spread(r, 'ep_cost', 1)} ({r['cost_median']:.0f}) | "
                     f"{r['goals']:.1f}{_spread(r, 'goals', 1)} | "
                     f"{dr} | {dc} | {r['plan_ms']:.0f} |")
    return lines + [""]


def _spread(row: dict, key: str, digits: int) -> str:
    """" ± the spread over seeds", or nothing for one seed (which has none to show)."""
    return f" ± {row[key + '_seed_std']:.{digits}f}" if row["seeds"] > 1 else ""


def _foresight_lines(study: Path) -> list[str]:
    path = study / "foresight.jsonl"
    if not path.exists():
        return []
    lines = ["### How far ahead the model sees a hazard coming", "",
             "Every hazard entry in the MPC episodes named, replayed open loop through the "
             "model from k decisions before it with the actions really taken "
             "(`scripts/study_foresight.py`): the predicted nearest-hazard reading at the "
             "entry (the truth is above 0.933 = 1 - 0.2/3), the share of rollouts that "
             "predict being inside, and the predicted cost summed over the window (the "
             "truth is at least 1).", ""]
    for r in _jsonl(path):
        lines += [f"Model {r['model']}, on {r['data']} ({r['entries']} entries):", "",
                  "| k decisions ahead | predicted reading | true reading | "
                  "predicted inside | predicted cost over the window |",
                  "|---|---|---|---|---|"]
        lines += [f"| {x['k']} | {x['predicted_nearest']:.3f} | {x['true_nearest']:.3f} | "
                  f"{x['share_predicted_inside']:.2f} | {x['predicted_cost_sum']:.2f} |"
                  for x in r["rows"]]
        lines.append("")
    return lines


def _stall_lines(study: Path) -> list[str]:
    path = study / "stalls.jsonl"
    if not path.exists():
        return []
    records = _jsonl(path)
    r0 = records[0]
    lines = ["### Where the return goes: stalls at a hazard's edge", "",
             "The MPC episodes each run collected in the iteration named (planned with the "
             "model of the iteration before; `scripts/study_stalls.py`), split into those "
             f"with return below {r0['low']:.0f} and the others: how many, their mean "
             "return and cost, the share of decisions spent close to a hazard (nearest "
             f"reading above {r0['near']:.2f}, within "
             f"{3.0 * (1.0 - r0['near']):.2f} m of its centre), the mean speed (m/s) and "
             "the share of decisions with the goal behind the car (more than 90 degrees off "
             "its heading, from the brightest goal-lidar bin); last, the correlation over "
             "all episodes between return and the share close to a hazard.", "",
             "| run (iteration) | low-return episodes | their return / cost | their share "
             "close / speed / goal behind | other episodes | their return / cost | their "
             "share close / speed / goal behind | correlation |",
             "|---|---|---|---|---|---|---|---|"]

    def cells(g: dict) -> str:
        if not g["episodes"]:
            return "0 | – | –"
        away = "" if g.get("share_away") is None else f" / {g['share_away']:.2f}"
        return (f"{g['episodes']} | {g['return']:.1f} / {g['cost']:.1f} | "
                f"{g['share_near']:.2f} / {g['speed']:.2f}{away}")
    for r in records:
        corr = r.get("corr_return_share_near")
        lines.append(f"| {r['run']} ({r['iteration']}) | {cells(r['low_return'])} | "
                     f"{cells(r['others'])} | "
                     f"{'' if corr is None else f'{corr:+.2f}'} |")
    return lines + [""]


def _plan_lines(study: Path) -> list[str]:
    path = study / "plans.jsonl"
    if not path.exists():
        return []
    lines = ["### Plans against the closed loop", "",
             "At every tenth decision of an episode on a fixed model (`scripts/study_plans.py`, "
             "the lever tables' episode seeds), the plan the planner chose and the best "
             "sequence it sampled are played open loop for their H decisions on a copy of "
             "the simulator, and set against what the closed loop then collects over the same "
             "H decisions. Mean return over H decisions: predicted by the model for the "
             "chosen plan, true for the chosen plan and the best sample played open loop, "
             "and collected in closed loop; the same for the decisions of low-return "
             "episodes (below 10).", "",
             "| model | planner change | decisions | predicted | open loop, chosen / best "
             "| closed loop | low-return: decisions | predicted | open loop, chosen / best | "
             "closed loop |", "|---|---|---|---|---|---|---|---|---|---|"]

    def cells(g: dict) -> str:
        if not g["decisions"]:
            return "0 | – | – | –"
        return (f"{g['decisions']} | {g['predicted_chosen']:.2f} | "
                f"{g['open_loop_chosen']:.2f} / {g['open_loop_best']:.2f} | "
                f"{g['closed_loop']:.2f}")
    for r in _jsonl(path):
        model = f"{Path(str(r['run'])).name}, iteration {r['iteration']}"
        lines.append(f"| {model} | {_kv(r['set'])} | {cells(r)} | {cells(r['low_return'])} |")
    return lines + [""]


def _probe_lines(study: Path) -> list[str]:
    parts = _lever_lines(study)
    path = study / "planner_probe.jsonl"
    if path.exists():
        parts += ["### Planner settings over one fixed model", "",
                  "A saved model of a run (its checkpoint after the iteration named); only the "
                  "planner changes, on new evaluation seeds. The run's own evaluation at that "
                  "iteration (table above) is the row without a change. `shield=mpc` checks "
                  "each planned action with the learned model; `shield_source=simulator` lets "
                  "the true simulator look ahead instead (privileged: an upper bound, not a "
                  "method).", "",
                  "| model | planner change | episodes | return | cost | goals |",
                  "|---|---|---|---|---|---|"]
        for r in _jsonl(path):
            change = ", ".join(f"{k}={v}" for k, v in r["set"].items()) or "none"
            model = f"{Path(str(r.get('run', '?'))).name}, iteration {r.get('iteration', '?')}"
            parts.append(f"| {model} | {change} | {len(r['episodes'])} | "
                         f"{r['ep_return_mean']:.2f} | {r['ep_cost_mean']:.1f} | "
                         f"{r['goals_mean']:.1f} |")
        parts.append("")
    path = study / "model_probe.jsonl"
    if path.exists():
        parts += ["### Other models, fitted on a run's data and planned with", "",
                  "Each model is fitted on a run's data (`car_heads_s0` unless named) up to "
                  "the iteration named (1: its 50 random episodes), then planned with CEM as "
                  "in that run. "
                  "'next-state cost' is g(next hazard lidar) trained on its rotations; "
                  "'as the run' keeps the run's own reward and cost networks. The rows of "
                  "one run are played on the same episode seeds.", "",
                  "| model | data through iteration | planner change | episodes | return | "
                  "cost | goals |", "|---|---|---|---|---|---|---|"]
        for r in _jsonl(path):
            kind = "as the run" if r.get("plain") else "next-state cost"
            run = Path(str(r.get("run", "car_heads_s0"))).name
            kind = kind if run == "car_heads_s0" else f"{run}: {kind}"
            parts.append(f"| {kind}, {_kv(r['model'])} | {r.get('data_iterations', 1)} | "
                         f"{_kv(r['plan'])} | {len(r['episodes'])} | {r['return']:.2f} | "
                         f"{r['cost']:.1f} | {r['goals']:.1f} |")
        parts.append("")
    path = study / "cost_models.json"
    if path.exists():
        data = json.loads(path.read_text())
        rule = data["lidar_rule_onpolicy"]
        parts += ["### Which cost model sees the hazards the planner drives into", "",
                  f"Trained on {data['random_rows']:,} random transitions; tested on held-out "
                  "random data, split two ways (a random 20% of the rows, as in the thesis, "
                  "or 20% of the episodes held out whole), and on "
                  f"{data['onpolicy_rows']:,} transitions of the planner's "
                  f"own episodes ({data['onpolicy_unsafe']} with cost), which no model saw. "
                  "Recall and precision at probability 0.5. For reference, the exact rule "
                  "'largest next hazard-lidar bin above 1 - r/3' has on-policy recall "
                  f"{rule['recall']:.2f} and precision {rule['precision']:.2f} (an action "
                  "block can touch a hazard and leave it again)." + (
                      " Mean planar speed: {random:.2f} m/s in the random data, {onpolicy:.2f} "
                      "on the planner's trajectories.".format(**data["mean_speed"])
                      if "mean_speed" in data else "") + (
                      f" Of the planner's costly steps, "
                      f"{data['onpolicy_unsafe_start_inside']:.0%} start inside a hazard "
                      "already." if "onpolicy_unsafe_start_inside" in data else "") + "".join(
                      f" '{v['variant']}' with the goal lidar of the planner's states set to "
                      "its random-data mean: on-policy recall "
                      f"{v['onpolicy_goal_lidar_at_random_mean']['recall']:.2f}."
                      for v in data["variants"]
                      if "onpolicy_goal_lidar_at_random_mean" in v), "",
                  "| cost model | random, rows held out: recall / precision | random, "
                  "episodes held out: recall / precision | on-policy: recall / precision | "
                  "g on the true next state: recall |",
                  "|---|---|---|---|---|"]

        def pair(v, key):
            r = v.get(key)
            return "" if r is None else f"{r['recall']:.2f} / {r['precision']:.2f}"

        for v in data["variants"]:
            true = v.get("onpolicy_true_next_state")
            parts.append(f"| {v['variant']} | {pair(v, 'heldout_random')} | "
                         f"{pair(v, 'heldout_random_episodes')} | {pair(v, 'onpolicy')} | "
                         f"{'' if true is None else format(true['recall'], '.2f')} |")
        parts.append("")
        dyn = [(v["variant"], v["lidar_rmse_rows"]) for v in data["variants"]
               if "lidar_rmse_rows" in v]
        if dyn:
            ref = dyn[0][1]
            parts += ["The dynamics of these models on the hazard lidar (row split): one-step "
                      "RMSE over all 16 bins / on the largest bin, which decides the cost / on "
                      "the appended nearest reading where the state has one; held-out random "
                      "data, then the planner's data. Predicting no change scores "
                      f"{ref['heldout']['no_change_bins']:.3f} / "
                      f"{ref['heldout']['no_change_largest_bin']:.3f} and "
                      f"{ref['onpolicy']['no_change_bins']:.3f} / "
                      f"{ref['onpolicy']['no_change_largest_bin']:.3f}.", ""]
            for name, d in dyn:
                def fmt(e):
                    near = e.get("nearest_entry")
                    return (f"{e['bins']:.3f} / {e['largest_bin']:.3f}"
                            + ("" if near is None else f" / {near:.3f}"))
                parts.append(f"* {name}: {fmt(d['heldout'])}; on-policy {fmt(d['onpolicy'])}")
            parts.append("")
    return parts + _foresight_lines(study) + _stall_lines(study) + _plan_lines(study)


def _kv(d: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in d.items()) or "none"


def _is_best(config: dict, mode: str = "interactive") -> bool:
    """Whether a run was started with the ``best`` preset's settings and number of rounds
    (the sizes of the random phase and of a round, and the evaluation, aside)."""
    ref = make_config("best", mode=mode, env_id=config.get("env_id",
                                                                    RunConfig.env_id)).to_dict()
    full = RunConfig.from_dict({k: v for k, v in config.items()
                                if k in RunConfig.__dataclass_fields__}).to_dict()
    keys = (set(SHOWN) - {"random_episodes", "episodes_per_iteration"}) | {"iterations"}
    return all(full[k] == ref[k] for k in keys) and full["env_id"] == ref["env_id"]


def _preset_config(run: Path) -> dict:
    """A run's config as the preset check sees it: a fork that continues its source
    unchanged counts with its source's number of rounds (it is that run, continued)."""
    config = json.loads((run / "config.json").read_text())
    source = continued_from(run)
    if source is not None and (run.parent / source / "config.json").exists():
        config = {**config, "iterations": json.loads(
            (run.parent / source / "config.json").read_text()).get("iterations")}
    return config


def fork_record(run: Path) -> dict | None:
    """A fork's ``fork.json`` (`course_lib.mpc.fork`) with ``changes`` less the number of
    iterations, which only says how far the fork went on; None if ``run`` is no fork."""
    path = Path(run) / "fork.json"
    if not path.exists():
        return None
    record = json.loads(path.read_text())
    return {**record, "changes": {k: v for k, v in record["changes"].items()
                                  if k != "iterations"}}


def continued_from(run: Path) -> str | None:
    """The source's name if ``run`` is a fork that changed nothing but the number of
    iterations (the same run continued), else None."""
    record = fork_record(run)
    return None if record is None or record["changes"] else Path(record["source"]).name


def _replayed(study: Path | None, targets: dict[str, float], mode: str) -> list[str]:
    """Lines for runs whose model, played under the preset as it is now on the run's own
    evaluation episodes (lever rows with ``episode_seeds == "eval"``), stands for a run
    of that preset: the random phase and the fit do not depend on the planner, and an
    unchanged planner repeats the run's evaluation exactly (tests/test_planner_probe.py)."""
    if study is None or not Path(study).is_dir():
        return []
    per_env, lines = {}, []
    for path in sorted(Path(study).glob("levers*.jsonl")):
        for row in _jsonl(path):
            run = Path(study) / Path(str(row["run"])).name
            if row.get("episode_seeds") != "eval" or not (run / "config.json").exists():
                continue
            config = {**_preset_config(run), **row["set"]}
            env_id = config.get("env_id")
            if env_id not in targets or not _is_best(config, mode):
                continue
            progress = read_progress(run)
            steps = max(r["env_steps"] for r in progress)
            hours = max(r["wall_s"] for r in progress) / 3600
            m = _means(row["episodes"])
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


def _target_line(runs: list[Path], targets: dict[str, float] = TARGET_RETURN,
                 mode: str = "interactive", study: Path | None = None) -> list[str]:
    # a fork with changes is a paired probe, not a new run; one without continues its
    # source, and then stands in for it (its rounds include the source's)
    source = {r: continued_from(r) for r in runs}
    # (a run with no evaluation episodes only fitted models for the lever tables)
    best = [r for r in runs if _is_best(_preset_config(r), mode)
            and (fork_record(r) is None or source[r])
            and _preset_config(r).get("eval_episodes", 1) > 0]
    continued = {source[r] for r in best if source[r]}
    best = [r for r in best if r.name not in continued]
    replayed = _replayed(study, targets, mode)
    if not best and not replayed:
        return []
    lines, per_env, hours_of = [], {}, {}
    for run in best:
        name = (f"`{run.name}` (`{source[run]}` continued unchanged)" if source[run]
                else f"`{run.name}`")
        cfg = json.loads((run / "config.json").read_text())
        summary = run / "summary.json"
        reached = json.loads(summary.read_text()).get("iteration", 0) if summary.exists() else 0
        if reached < cfg.get("iterations", 1):
            done = closed_loop_rows(run)
            if done:
                r = done[-1]
                lines.append(f"* {name}: in progress, so not counted below; at "
                             f"iteration {r['iteration']} of {cfg.get('iterations')} "
                             f"({r['env_steps']:,} env steps) return {r['ep_return']:.2f}, "
                             f"cost {r['ep_cost']:.1f}, goals {r['goals']:.1f} over "
                             f"{r['episodes']} episodes.")
            continue
        _, ev = final_episodes(run)
        m = _means(ev)
        progress = read_progress(run)
        steps = max(r["env_steps"] for r in progress)
        hours = max(r["wall_s"] for r in progress) / 3600
        env_id = cfg["env_id"]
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
        preset = make_config("best", mode="interactive", env_id=env_id).to_dict()
        now[env_id.split("/")[-1]] = f"{settings(preset)}, iterations={preset['iterations']}"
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
            "episodes (`planner_probe.py --episode-seeds eval`; with the planner unchanged "
            "this repeats the run's evaluation exactly) and listed as replayed.", "",
            *lines, *replayed, ""]


def study_section(study: Path, baseline_runs: list[Path] = ()) -> list[str]:
    """The markdown lines of the study section (empty when ``study`` does not exist)."""
    study = Path(study)
    if not study.is_dir():
        return []
    runs = sorted(p for p in study.iterdir() if (p / "progress.csv").exists())
    runs = [*baseline_runs, *runs]
    parts = ["## Issue 10: what it takes to solve Goal1 safely", "",
             "The closed-loop rows and the single-model probes are one training seed each, so "
             "read differences of a few goals or a few dozen cost as noise; the planner-lever "
             "table and the `best` preset's summary have three. Return, cost and goals per 1000-step evaluation episode: mean ± "
             "standard deviation over the episodes (and the median cost, since a few "
             "episodes stuck in a hazard dominate the mean).", "",
             "### Closed loop", "",
             "SafeCarGoal1, except the runs named `point_...` (SafePointGoal1). The first "
             "iteration's model is fitted on random-action data only; every later one on "
             "that plus all MPC episodes so far (Algorithm 4).", "",
             *_closed_loop_table(runs), ""]
    parts += _paired_lines(runs)
    parts += _random_phase_lines(runs)
    parts += _target_line(runs, study=study)
    parts += _probe_lines(study)
    lessons = study / "lessons.md"
    if lessons.exists():
        parts += [lessons.read_text().strip(), ""]
    return parts
