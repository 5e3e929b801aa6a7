"""How far ahead does a learned model see a hazard coming?

For every hazard entry in a run's MPC episodes (the first costly decision after a safe
one), the model is rolled out open loop from k decisions before the entry with the
actions that were really taken, k = 1..8. Reported per k: the predicted nearest-hazard
reading at the entry against the true one, the share of rollouts that predict being
inside (reading above 1 - r/3), and the predicted cost summed over the window (the true
sum is at least 1). The model must see the nearest reading as a state entry
(``obs_nearest="hazards_lidar"``); episodes saved without it get it appended here.
Appends one JSON line per (model, data) to ``--out``; the study page's "How far ahead"
table (docs/results.md) is made of them.

    python -m course_lib_study.scripts.study_foresight runs/study/car_near_g_s0 --iteration 1 \\
        --data runs/study/car_heads_s0 --data-iteration 2 --out runs/study/foresight.jsonl
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

import course_lib
from course_lib_study.scripts.shared import append_line, load_model, open_run


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.study_foresight",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model_run")
    p.add_argument("--iteration", type=int, required=True, help="the model's checkpoint")
    p.add_argument("--data", required=True, help="the run whose MPC episodes are replayed")
    p.add_argument("--data-iteration", type=int, required=True)
    p.add_argument("--max-k", type=int, default=8)
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    run, run_cfg = open_run(args.model_run)
    model, _ = load_model(run, run_cfg, args.iteration)
    # The env's own layout: its hazard lidar, and the index the appended reading gets
    # (the raw observation's width), so the Car and the Point both work.
    env = course_lib.make(run_cfg.env_id)
    lidar, nearest = env.obs_layout["hazards_lidar"], env.observation_space.shape[0]
    if model.state_dim != nearest + 1:
        raise ValueError(f"model_run: its model has {model.state_dim} state entries, expected "
                         f"a run with obs_nearest='hazards_lidar' ({nearest + 1})")
    data, data_cfg = open_run(args.data)
    if data_cfg.env_id != run_cfg.env_id:
        raise ValueError(f"--data: a run on {data_cfg.env_id}, expected one on "
                         f"{run_cfg.env_id} like the model's")
    inside = 1.0 - env.hazard_radius / 3.0
    per_k = {k: {"pred": [], "true": [], "cost": []} for k in range(1, args.max_k + 1)}
    entries = 0
    for i in range(data.count(args.data_iteration, "mpc")):
        ep = data.load_episode(args.data_iteration, "mpc", i)[1]
        s, a, s1, c = ep["states"], ep["actions"], ep["next_states"], ep["costs"]
        if s.shape[1] == nearest:
            s = np.concatenate([s, s[:, lidar].max(1, keepdims=True)], 1)
            s1 = np.concatenate([s1, s1[:, lidar].max(1, keepdims=True)], 1)
        s, a, s1 = (x.astype(np.float32) for x in (s, a, s1))
        starts = [t for t in range(1, len(c)) if c[t] > 0 and c[t - 1] == 0]
        entries += len(starts)
        for te in starts:
            for k in per_k:
                t0 = te - k + 1
                if t0 < 0:
                    continue
                state, total = torch.from_numpy(s[t0:t0 + 1]), 0.0
                with torch.no_grad():
                    for u in range(t0, te + 1):
                        pred = model.predict(state, torch.from_numpy(a[u:u + 1]))
                        state, total = pred.next_states, total + float(pred.costs[0])
                per_k[k]["pred"].append(float(state[0, nearest]))
                per_k[k]["true"].append(float(s1[te, nearest]))
                per_k[k]["cost"].append(total)
    rows = []
    for k, v in per_k.items():
        pred = np.asarray(v["pred"])
        rows.append({"k": k, "n": len(pred), "predicted_nearest": float(pred.mean()),
                     "true_nearest": float(np.mean(v["true"])),
                     "share_predicted_inside": float((pred > inside).mean()),
                     "predicted_cost_sum": float(np.mean(v["cost"]))})
    line = {"model": f"{Path(args.model_run).name}, iteration {args.iteration}",
            "data": f"{Path(args.data).name}, iteration {args.data_iteration} (MPC)",
            "entries": entries, "rows": rows}
    append_line(args.out, line)
    print(json.dumps(line))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
