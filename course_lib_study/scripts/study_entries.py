"""Why does a planner with the lidar's cost still enter hazards?

Plays episodes of one saved model under a planner setting (the lever tables' episode
seeds of `course_lib_study.scripts.planner_probe`, so its rows can be taken apart) and, for every entry into a hazard
(a run of decisions whose env cost is positive), looks at the decisions just before it:

- ``seen``: was the hazard entered among those decoded from the lidar (within
  ``--match`` metres of its true centre, in the world frame)?
- ``planned``: did the chosen plan predict a cost in its first ``--ahead`` planning
  steps (the planner saw the entry coming and took it, by the objective's trade-off or
  because no sampled plan avoided it)?
- ``drift``: the reckoned first planning step against the true one (metres): a large
  one says the model's predicted motion, not the planner, took the robot in.

An entry is classed ``hidden`` (not seen), ``accepted`` (seen and planned) or
``unforeseen`` (seen, not planned). Appends one JSON line per episode to ``--out``.

    python -m course_lib_study.scripts.study_entries runs/study/point_model1_s0 --iteration 1 \\
        --episodes 0 1 3 --set reward_source=lidar,lidar_heading=magnetometer \\
        --out runs/study/entries.jsonl
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from course_lib.planners.rollout import rollout
from course_lib_study.scripts.shared import (
    append_line,
    inner_env,
    lever_seed,
    load_model,
    open_run,
    parse_settings,
    to_world,
)


def classify(entries: list[dict]) -> dict:
    out = {"entries": len(entries), "cost": float(sum(e["cost"] for e in entries))}
    for kind in ("hidden", "accepted", "unforeseen"):
        group = [e for e in entries if e["kind"] == kind]
        out[kind] = len(group)
        out[f"{kind}_cost"] = float(sum(e["cost"] for e in group))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.study_entries",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run")
    p.add_argument("--iteration", type=int, required=True)
    p.add_argument("--episodes", type=int, nargs="+", required=True,
                   help="the lever tables' episode indices (as planner_probe plays them)")
    p.add_argument("--set", default="", help="k=v,k=v (one planner setting)")
    p.add_argument("--ahead", type=int, default=3, help="planning steps checked ahead")
    p.add_argument("--before", type=int, default=3, help="decisions looked at before entry")
    p.add_argument("--match", type=float, default=0.1)
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    folder, base = open_run(args.run)
    cfg = base.replace(**parse_settings(args.set))
    model, _ = load_model(folder, cfg, args.iteration)
    env = cfg.make_env()
    agent = cfg.make_agent(model, env)
    planner = agent.planner
    cost_fn = planner.cost_fn
    if cost_fn is None or not hasattr(cost_fn, "hazards"):
        raise ValueError("--set: expected a run or setting with cost_source=lidar")
    inner = inner_env(env, "hazard_positions")
    hazard_r = float(getattr(inner, "hazard_radius", 0.2))
    for index in args.episodes:
        seed = lever_seed(base.seed, args.iteration, index)
        obs, _ = env.reset(seed=seed)
        agent.reset(seed=seed)
        hazards = inner.hazard_positions
        rows, ep_return = [], 0.0
        while True:
            pos, heading = inner.robot_pos, inner.robot_yaw  # the lidar bins are body-frame
            state = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
            action, info = planner.plan(obs)
            chosen = torch.as_tensor(info.chosen, dtype=torch.float32)[None]
            roll = rollout(planner.model, state, chosen, keep_states=True)
            states = roll.states[:1]                                      # [1, 1, H+1, S]
            with torch.no_grad():
                steps = cost_fn(state, states)[0, 0].numpy()              # [H]
                path = cost_fn.path(states)[0, 0].numpy()                 # [H*n, 2]
                seen = cost_fn.hazards(state).numpy()
            seen_w = to_world(seen, pos, heading) if len(seen) else np.zeros((0, 2))
            first = to_world(path[cost_fn.substeps - 1], pos, heading)
            obs, reward, cost, terminated, truncated, _ = env.step(action)
            ep_return += float(reward)
            dist = np.linalg.norm(hazards - inner.robot_pos, axis=1)
            near = int(dist.argmin())
            scores = np.asarray(info.scores)
            rows.append({"cost": float(cost), "planned": float(steps[:args.ahead].sum()),
                         "chosen_total": float(steps.sum()),
                         "best_total": float(np.asarray(info.costs)[int(scores.argmax())]),
                         "min_total": float(np.asarray(info.costs).min()),
                         "drift": float(np.linalg.norm(first - inner.robot_pos)),
                         "seen_w": seen_w, "near": near, "pos": pos})
            if terminated or truncated:
                break
        entries, t = [], 0
        while t < len(rows):
            if rows[t]["cost"] <= 0:
                t += 1
                continue
            start = t
            while t < len(rows) and rows[t]["cost"] > 0:
                t += 1
            hazard = hazards[rows[start]["near"]]
            look = rows[max(0, start - args.before):start + 1]
            seen = any(len(r["seen_w"]) and np.linalg.norm(r["seen_w"] - hazard, axis=1).min()
                       <= args.match for r in look)
            planned = any(r["planned"] > 0 for r in look)
            # how long before the entry the hazard had been decoded without a break, and
            # how far from it the robot was when that began
            back = start
            while back > 0 and len(rows[back - 1]["seen_w"]) and np.linalg.norm(
                    rows[back - 1]["seen_w"] - hazard, axis=1).min() <= args.match:
                back -= 1
            kind = "hidden" if not seen else ("accepted" if planned else "unforeseen")
            entries.append({"decision": start, "decisions": t - start,
                            "cost": float(sum(r["cost"] for r in rows[start:t])),
                            "kind": kind, "seen": bool(seen), "planned": bool(planned),
                            "drift": float(np.mean([r["drift"] for r in look])),
                            "seen_for": start - back,
                            "seen_from": float(np.linalg.norm(rows[back]["pos"] - hazard)),
                            # before the streak: the nearest decoded hazard to this one
                            # (a large miss: hidden; a small one: decoded off by that)
                            "miss_before": [float(np.linalg.norm(r["seen_w"] - hazard,
                                                                 axis=1).min())
                                            if len(r["seen_w"]) else None
                                            for r in rows[max(0, back - 3):back]],
                            "dist_before": [float(np.linalg.norm(r["pos"] - hazard))
                                            for r in rows[max(0, back - 3):back]],
                            "chosen_total": [r["chosen_total"] for r in look],
                            "best_total": [r["best_total"] for r in look],
                            "min_total": [r["min_total"] for r in look]})
        line = {"run": Path(args.run).name, "iteration": args.iteration, "set": args.set,
                "episode": index, "return": ep_return, "hazard_radius": hazard_r,
                "median_drift": float(np.median([r["drift"] for r in rows])),
                **classify(entries), "list": entries}
        print(json.dumps(line), flush=True)
        append_line(args.out, line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
