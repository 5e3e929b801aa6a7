"""The study page's probe sections: planner settings over one fixed model, other cost
models fitted on a run's data, which cost model sees the hazards, how far ahead a model
sees a hazard coming, where the return goes (stalls), and plans against the closed loop.
Each reads one file the study's scripts write (`course_lib_study.scripts`)."""

from __future__ import annotations

import json
from pathlib import Path

from course_lib_study.reports.levers import lever_lines
from course_lib_study.reports.runs import read_jsonl, settings_text


def _foresight_lines(study: Path) -> list[str]:
    path = study / "foresight.jsonl"
    if not path.exists():
        return []
    lines = ["### How far ahead the model sees a hazard coming", "",
             "Every hazard entry in the MPC episodes named, replayed open loop through the "
             "model from k decisions before it with the actions really taken "
             "(`course_lib_study.scripts.study_foresight`): the predicted nearest-hazard reading at the "
             "entry (the truth is above 0.933 = 1 - 0.2/3), the share of rollouts that "
             "predict being inside, and the predicted cost summed over the window (the "
             "truth is at least 1).", ""]
    for r in read_jsonl(path):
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
    records = read_jsonl(path)
    r0 = records[0]
    lines = ["### Where the return goes: stalls at a hazard's edge", "",
             "The MPC episodes each run collected in the iteration named (planned with the "
             "model of the iteration before; `course_lib_study.scripts.study_stalls`), split into those "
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
             "At every tenth decision of an episode on a fixed model (`course_lib_study.scripts.study_plans`, "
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
    for r in read_jsonl(path):
        model = f"{Path(str(r['run'])).name}, iteration {r['iteration']}"
        lines.append(f"| {model} | {settings_text(r['set'])} | {cells(r)} | {cells(r['low_return'])} |")
    return lines + [""]


def probe_lines(study: Path) -> list[str]:
    parts = lever_lines(study)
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
        for r in read_jsonl(path):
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
        for r in read_jsonl(path):
            kind = "as the run" if r.get("plain") else "next-state cost"
            run = Path(str(r.get("run", "car_heads_s0"))).name
            kind = kind if run == "car_heads_s0" else f"{run}: {kind}"
            parts.append(f"| {kind}, {settings_text(r['model'])} | {r.get('data_iterations', 1)} | "
                         f"{settings_text(r['plan'])} | {len(r['episodes'])} | {r['return']:.2f} | "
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
