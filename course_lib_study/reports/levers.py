"""The study page's planner-lever tables: planner settings played over the same fixed
models of several training seeds, on the same episode seeds, so that only the planner
differs (``levers*.jsonl``, written by `course_lib_study.scripts.planner_probe` through
the planner-lever steps of ``sweeps/study.toml``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from course_lib_study.reports.runs import read_jsonl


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
                          "cost read off the lidar (`cost_source`; What the study teaches, "
                          "point 22); the row 'none' plans with the learned cost, as the "
                          "earlier preset did",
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
                                 "heading is read off the predicted magnetometer (What the "
                                 "study teaches, point 23), "
                                 "then with a larger penalty and with the hazards covered "
                                 "where the lidar may hide them (point 24), and with the "
                                 "way round them as the reward, over the cover less what "
                                 "the last decisions' readings rule out (point 25, the "
                                 "preset now); "
                                 "'none' is the preset as it was before point 23",
    "levers_point_cover_bins.jsonl": "SafePointGoal1: the same `point_model1_s*` models with "
                                     "the cover as first written (commit d9a86ed), an arc "
                                     "over the whole of each bin that may hide a hazard "
                                     "(What the study teaches, point 24); the lidar reward "
                                     "and magnetometer heading "
                                     "throughout",
    "levers_point_eval.jsonl": "SafePointGoal1: the best preset's own three runs "
                               "(`point_best_reward_s*`, the same models as "
                               "`point_model1_s*`) played on their own evaluation episodes "
                               "(`planner_probe --episode-seeds eval`), under the planner "
                               "changes of What the study teaches, point 25; 'none' would "
                               "be the preset as "
                               "it was, whose evaluation is the closed-loop table's",
    "levers_car_reward.jsonl": "SafeCarGoal1: the best preset's Car models after the random "
                               "phase (`car_first_s*`: `car_best_lidar_s*`'s config and "
                               "seeds, rerun under MuJoCo 4.1.0), the same changes as on the "
                               "Point (What the study teaches, point 23); 'none' is the Car "
                               "preset as it is",
}


def lever_lines(study: Path) -> list[str]:
    lines = []
    for path in sorted(study.glob("levers*.jsonl")):
        lines += lever_table(read_jsonl(path), LEVER_GROUPS.get(path.name, path.stem))
    return lines


def lever_table(records: list[dict], group: str) -> list[str]:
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
