"""Evaluate one saved model under different planner settings (the study's planner levers).

The model is fixed (a run folder's checkpoint); only the planner, its objective and the
shield change, so the differences are the planner's alone. Appends one JSON line per
condition to ``--out`` (resumable: conditions already there are skipped). A condition
with ``value_weight`` or ``cost_to_go_weight`` on a model saved without a value fits one
first, on the run's MPC episodes up to ``--iteration`` (as the loop would have); one that
changes a pair network's setting (``pair_pos_weight``, ...) refits the pair networks on
every episode up to ``--iteration``, as that iteration's fit would have.
The lever table's episode seeds are its own; with ``--episode-seeds eval`` they are the
run's own evaluation episodes, which an unchanged setting repeats exactly (a test), so
a changed one is measured on the episodes a run with it would have played. The lever
tables of the study page (docs/results.md) are made of these lines.

    python -m course_lib_study.scripts.planner_probe runs/study/car_heads_s0 --iteration 1 \\
        --episodes 3 --out runs/study/planner_probe.jsonl \\
        --set cost_penalty=10 --set objective=feasibility,cost_threshold=0.5
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from course_lib.mpc.agent import run_episode
from course_lib.mpc.loop import episode_seed, folder_buffer
from course_lib_study.fork import refits_pairs
from course_lib_study.pairs import fit_critic
from course_lib_study.scripts.shared import (
    append_line,
    lever_seed,
    load_model,
    open_run,
    parse_settings,
)
from course_lib_study.value import fit_value, value_features


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.planner_probe",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="run folder")
    p.add_argument("--iteration", type=int, default=None,
                   help="the checkpoint to play (default: the latest)")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--out", required=True, help="JSON-lines file the rows are appended to")
    p.add_argument("--set", action="append", default=[], help="k=v,k=v (one condition)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--episode-seeds", choices=("lever", "eval"), default="lever",
                   help="lever: the lever table's own episodes (the default); eval: the "
                        "run's own evaluation episodes, as the loop plays them after the "
                        "fit, so a setting is measured on the episodes a preset run with "
                        "it would have played (the model is the same: the random phase "
                        "and fit do not depend on the planner)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    folder, base = open_run(args.run)
    model, iteration = load_model(folder, base, args.iteration)
    saved_value, saved_pairs = getattr(model, "value", None), getattr(model, "pairs", None)
    out = Path(args.out)
    done = set()
    if out.exists():
        done = {(r["run"], r["iteration"], json.dumps(r["set"], sort_keys=True),
                 r.get("episode_seeds", "lever"))
                for r in map(json.loads, out.read_text().splitlines())}
    for text in args.set or [""]:
        changes = parse_settings(text)
        key = (str(args.run), iteration, json.dumps(changes, sort_keys=True),
               args.episode_seeds)
        if key in done:
            continue
        cfg = base.replace(**changes)
        model.value = saved_value
        if cfg.study.uses_value and (model.value is None
                                     or model.value.discount != cfg.study.value_discount):
            # a run trained without a value (or another discount): fit one on its MPC
            # episodes up to this iteration, as the loop would have
            data = folder_buffer(folder, model.state_dim, model.action_dim,
                                 through=iteration).arrays()
            model.value, scores = fit_value(data, model.state_dim, cfg.study.value_discount,
                                            seed=base.seed * 1000 + iteration,
                                            features=value_features(cfg))
            print("value fit:", scores, flush=True)
        env = cfg.make_env()
        model.pairs = saved_pairs
        if refits_pairs(cfg, base) or (cfg.study.uses_pairs and saved_pairs is None):
            data = folder_buffer(folder, model.state_dim, model.action_dim,
                                 through=iteration).arrays()
            model.pairs, scores = fit_critic(cfg, data, env, iteration)
            print("pair fit:", scores, flush=True)
        agent = cfg.make_agent(model, env)  # behind the shield where cfg.study.shield says
        eps = []
        for i in range(args.episodes):
            seed = (episode_seed(base.seed, iteration, "eval", i)
                    if args.episode_seeds == "eval" else lever_seed(base.seed, iteration, i))
            ep = run_episode(env, agent, seed=seed, max_steps=cfg.loop.max_episode_steps)
            eps.append({"ep_return": ep.ep_return, "ep_cost": ep.ep_cost, "goals": ep.goals,
                        "plan_ms": ep.plan_ms})
            print(changes, i, f"return {ep.ep_return:.2f} cost {ep.ep_cost:.0f} goals "
                  f"{ep.goals} plan {ep.plan_ms:.0f} ms", flush=True)
        row = {"run": str(args.run), "iteration": iteration, "set": changes,
               **({"episode_seeds": "eval"} if args.episode_seeds == "eval" else {}),
               "episodes": eps, "time": time.strftime("%Y-%m-%d %H:%M:%S")}
        for k in ("ep_return", "ep_cost", "goals"):
            row[f"{k}_mean"] = float(np.mean([e[k] for e in eps]))
        append_line(out, row)
        print(json.dumps({k: v for k, v in row.items() if k != "episodes"}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
