"""Fit a cost-model variant on a run's random data, then plan with it.

The variant starts from the run's config with the cost read from the predicted next
hazard lidar, trained on every rotation of it (``cost_input=next_state``,
``cost_features=hazards_lidar``, ``cost_rotations=True``, 40 epochs); ``MODEL`` and
``PLAN`` (JSON) change the model and the planner. It is fitted on the run's iteration-1
random episodes (``--data-iterations``: and the MPC episodes up to there), then played
for ``EPISODES`` episodes on the lever tables' episode seeds; one JSON line is appended
to ``--out``. The results are the study page's "Other models" table (docs/results.md).

    python -m course_lib_study.scripts.model_probe NAME MODEL PLAN EPISODES
    python -m course_lib_study.scripts.model_probe nm2_l5 '{"cost_lookahead": 2}' \\
        '{"cost_penalty": 5}' 3        # about 2 minutes on one core
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from course_lib.models import ReplayBuffer
from course_lib.mpc.agent import run_episode
from course_lib_study.scripts.shared import append_line, lever_seed, open_run

NEXT_STATE = {"cost_input": "next_state", "cost_features": "hazards_lidar",
              "cost_rotations": True, "separate_cost": False, "epochs": 40}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.model_probe",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", help="the variant's name in the output")
    p.add_argument("model", type=json.loads, help="model settings as JSON")
    p.add_argument("plan", type=json.loads, help="planner settings as JSON")
    p.add_argument("episodes", type=int)
    p.add_argument("--run", default="runs/study/car_heads_s0")
    p.add_argument("--out", default="runs/study/model_probe.jsonl")
    p.add_argument("--plain", action="store_true",
                   help="start from the run's own config, not the next-state cost")
    p.add_argument("--data-iterations", type=int, default=1,
                   help="fit on the run's data up to this iteration (random and MPC)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    src, base = open_run(args.run)
    cfg = base.replace(**{**({} if args.plain else NEXT_STATE), **args.model})
    env = cfg.make_env()
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    buf = ReplayBuffer(obs_dim, act_dim, capacity=2_000_000)
    for it in range(1, args.data_iterations + 1):
        phase = "random" if it == 1 else "mpc"
        for i in range(src.count(it, phase)):
            buf.add_episode(**src.load_episode(it, phase, i)[1], iteration=it)
    start = time.perf_counter()
    model = cfg.make_model(obs_dim, act_dim, env)
    curve = model.fit(buf, progress=False, seed=1)
    fit_s = time.perf_counter() - start
    cfg = cfg.replace(**args.plan)
    agent = cfg.make_agent(model, env)
    res = []
    for i in range(args.episodes):
        # the planner probes' episode seeds (those of seed 0 unchanged from before)
        ep = run_episode(env, agent, seed=lever_seed(base.seed, 1, i))
        res.append((ep.ep_return, ep.ep_cost, ep.goals))
        print(f"{args.name} {i}: return {ep.ep_return:.2f} cost {ep.ep_cost:.0f} goals "
              f"{ep.goals} plan {ep.plan_ms:.0f} ms", flush=True)
    r = np.array(res, dtype=np.float64).reshape(-1, 3)
    line = {"name": args.name, "run": str(args.run), "model": args.model, "plan": args.plan,
            "fit_s": fit_s, "plain": args.plain, "data_iterations": args.data_iterations,
            "recall": curve.cost_recall[-1] if curve.cost_recall else None,
            "precision": curve.cost_precision[-1] if curve.cost_precision else None,
            "return": r[:, 0].mean(), "cost": r[:, 1].mean(), "goals": r[:, 2].mean(),
            "episodes": res}
    append_line(args.out, line)
    print(json.dumps(line), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
