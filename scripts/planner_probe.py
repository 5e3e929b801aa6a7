"""Evaluate one saved model under different planner settings (issue 10's planner levers).

The model is fixed (a run folder's checkpoint); only the planner, its objective and the
shield change, so the differences are the planner's alone. Appends one JSON line per
condition to ``--out`` (resumable: conditions already there are skipped). A condition
with ``value_weight`` or ``cost_to_go_weight`` on a model saved without a value fits one
first, on the run's MPC episodes up to ``--iteration`` (as the loop would have).
The lever table's episode seeds are its own; with ``--episode-seeds eval`` they are the
run's own evaluation episodes, which an unchanged setting repeats exactly (a test), so
a changed one is measured on the episodes a run with it would have played.

    .venv/bin/python scripts/planner_probe.py runs/study/car_heads_s0 --iteration 1 \\
        --episodes 3 --out runs/study/planner_probe.jsonl \\
        --set cost_penalty=10 --set objective=feasibility,cost_threshold=0.5
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path

import numpy as np
import torch


def parse(text: str) -> dict:
    """``"k=v,k=v"`` -> a dict; values are JSON where they parse (numbers, true, a list
    like ["a","b"], whose commas do not split), else text."""
    out = {}
    for item in re.split(r",(?![^\[]*\])", text):
        key, value = item.split("=", 1)
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def main() -> None:
    from course_lib.models import DynamicsModel
    from course_lib.mpc.agent import run_episode
    from course_lib.mpc.loop import (
        episode_seed,
        fit_value,
        folder_buffer,
        make_agent,
        make_env,
        make_shield,
        shielded,
        value_features,
    )
    from course_lib.mpc.runfolder import RunFolder
    from course_lib.safety import ShieldedAgent

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--iteration", type=int, default=None)
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--out", required=True)
    p.add_argument("--set", action="append", default=[], help="k=v,k=v (one condition)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--episode-seeds", choices=("lever", "eval"), default="lever",
                   help="lever: the lever table's own episodes (the default); eval: the "
                        "run's own evaluation episodes, as the loop plays them after the "
                        "fit, so a setting is measured on the episodes a preset run with "
                        "it would have played (the model is the same: the random phase "
                        "and fit do not depend on the planner)")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    folder = RunFolder.open(args.run)
    base = folder.config()
    iteration = args.iteration or folder.latest_checkpoint()[0]
    model = DynamicsModel.load(folder.checkpoint_path(iteration), device="cpu")
    saved_value = model.value
    out = Path(args.out)
    done = set()
    if out.exists():
        done = {(r["run"], r["iteration"], json.dumps(r["set"], sort_keys=True),
                 r.get("episode_seeds", "lever"))
                for r in map(json.loads, out.read_text().splitlines())}
    for text in args.set or [""]:
        changes = parse(text) if text else {}
        key = (str(args.run), iteration, json.dumps(changes, sort_keys=True),
               args.episode_seeds)
        if key in done:
            continue
        cfg = base.replace(**changes)
        model.value = saved_value
        if (cfg.value_weight > 0 or cfg.cost_to_go_weight > 0) and (
                model.value is None or model.value.discount != cfg.value_discount):
            # a run trained without a value (or another discount): fit one on its MPC
            # episodes up to this iteration, as the loop would have
            data = folder_buffer(folder, model.state_dim, model.action_dim,
                                 through=iteration).arrays()
            model.value, scores = fit_value(data, model.state_dim, cfg.value_discount,
                                            seed=base.seed * 1000 + iteration,
                                            features=value_features(cfg))
            print("value fit:", scores, flush=True)
        env = make_env(cfg)
        agent = make_agent(cfg, model, env.action_space, env)
        if shielded(cfg, "eval"):
            agent = ShieldedAgent(make_shield(cfg, env, model), agent)
        eps = []
        for i in range(args.episodes):
            seed = (episode_seed(base.seed, iteration, "eval", i)
                    if args.episode_seeds == "eval"
                    else episode_seed(base.seed + 20_000, iteration, "evaluate", i))
            ep = run_episode(env, agent, seed=seed, max_steps=cfg.max_episode_steps)
            eps.append({"ep_return": ep.ep_return, "ep_cost": ep.ep_cost, "goals": ep.goals,
                        "plan_ms": ep.plan_ms})
            print(changes, i, f"return {ep.ep_return:.2f} cost {ep.ep_cost:.0f} goals "
                  f"{ep.goals} plan {ep.plan_ms:.0f} ms", flush=True)
        row = {"run": str(args.run), "iteration": iteration, "set": changes,
               **({"episode_seeds": "eval"} if args.episode_seeds == "eval" else {}),
               "episodes": eps, "time": time.strftime("%Y-%m-%d %H:%M:%S")}
        for k in ("ep_return", "ep_cost", "goals"):
            row[f"{k}_mean"] = float(np.mean([e[k] for e in eps]))
        with out.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        print(json.dumps({k: v for k, v in row.items() if k != "episodes"}), flush=True)


if __name__ == "__main__":
    main()
