"""Do the plans fail, or does following them fail?

At every ``--every``-th decision of an MPC episode on a saved model, the plan the planner
chose and the best sequence it sampled are each played open loop, for all their H
decisions, on a copy of the simulator (`GoalEnv.snapshot` / `restore`), and their true
return is set against the return the closed loop then actually collects over the same H
decisions. If the open-loop plans earn what the closed loop does not, the model and
the sampler are not the problem: the receding horizon is, because each decision follows
the first action of a different plan. One JSON line per run and planner setting; the
study page's "Plans against the closed loop" table (docs/results.md) is made of them.

    python -m course_lib_study.scripts.study_plans runs/study/car_best_margin_s0 --iteration 2 \\
        --episodes 10 --out runs/study/plans.jsonl
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from course_lib_study.scripts.shared import (
    append_line,
    inner_env,
    lever_seed,
    load_model,
    open_run,
)


def realised(rewards: np.ndarray, starts: list[int], horizon: int) -> list[float]:
    """The closed loop's return over the H decisions after each start (cut at the end)."""
    return [float(rewards[t:t + horizon].sum()) for t in starts]


def summarise(rows: list[dict]) -> dict:
    """Means over all checked decisions, and over those of low-return episodes."""
    def mean(key, subset):
        values = [r[key] for r in subset]
        return float(np.mean(values)) if values else None

    low = [r for r in rows if r["episode_return"] < 10]
    keys = ("predicted_chosen", "open_loop_chosen", "open_loop_best", "closed_loop")
    return {"decisions": len(rows), **{k: mean(k, rows) for k in keys},
            "low_return": {"decisions": len(low), **{k: mean(k, low) for k in keys}}}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.study_plans",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run")
    p.add_argument("--iteration", type=int, required=True)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--every", type=int, default=10, help="check every n-th decision")
    p.add_argument("--set", default="", help="planner changes as JSON, e.g. "
                   '\'{"replan_every": 2}\'')
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    folder, base = open_run(args.run)
    changes = json.loads(args.set) if args.set else {}
    cfg = base.replace(**changes)
    model, _ = load_model(folder, cfg, args.iteration)
    env = cfg.make_env()
    agent = cfg.make_agent(model, env)
    inner = inner_env(env, "snapshot")

    def open_loop(actions) -> float:
        snap, total = inner.snapshot(), 0.0
        for a in actions:
            _, r, _, terminated, truncated, _ = env.step(np.asarray(a, np.float64))
            total += float(r)
            if terminated or truncated:
                break
        inner.restore(snap)
        return total

    rows = []
    for i in range(args.episodes):  # the lever tables' episode seeds
        seed = lever_seed(base.seed, args.iteration, i)
        obs, _ = env.reset(seed=seed)
        agent.reset(seed=seed)
        rewards, checks = [], []
        info = None
        for t in range(10_000):
            action = agent.act(obs)
            just_planned = agent.last_info is not info  # a new plan, not a stored action
            info = agent.last_info
            if t % args.every == 0 and just_planned:
                best = int(np.argmax(info.scores))
                predicted = float(agent.planner.evaluate(
                    obs, torch.as_tensor(info.chosen[None]))[0][0])
                checks.append({"t": t, "predicted_chosen": predicted,
                               "open_loop_chosen": open_loop(info.chosen),
                               "open_loop_best": open_loop(info.sequences[best])})
            obs, r, _, terminated, truncated, _ = env.step(action)
            rewards.append(float(r))
            if terminated or truncated:
                break
        rewards = np.asarray(rewards)
        closed = realised(rewards, [c["t"] for c in checks], cfg.plan.horizon)
        for c, value in zip(checks, closed, strict=True):
            rows.append({**c, "closed_loop": value, "episode": i,
                         "episode_return": float(rewards.sum())})
        print(f"episode {i}: return {rewards.sum():.2f}", flush=True)
    record = {"run": str(args.run), "iteration": args.iteration, "set": changes,
              "episodes": args.episodes, "horizon": cfg.plan.horizon, **summarise(rows),
              "time": time.strftime("%Y-%m-%d %H:%M:%S")}
    append_line(args.out, record)
    print(json.dumps(record), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
