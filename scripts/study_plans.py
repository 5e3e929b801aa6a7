"""Do the plans fail, or does following them fail? (issue 10's study)

At every ``--every``-th decision of an MPC episode on a saved model, the plan the planner
chose and the best sequence it sampled are each played open loop, for all their H
decisions, on a copy of the simulator (`GoalEnv.snapshot` / `restore`), and their true
return is set against the return the closed loop then actually collects over the same H
decisions. If the open-loop plans earn what the closed loop does not, the model and
the sampler are not the problem: the receding horizon is, because each decision follows
the first action of a different plan. One JSON line per run and planner setting.

    .venv/bin/python scripts/study_plans.py runs/study/car_best_margin_s0 --iteration 2 \\
        --episodes 10 --out runs/study/plans.jsonl
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch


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


def main() -> None:
    from course_lib.models import DynamicsModel
    from course_lib.mpc.loop import episode_seed, make_agent, make_env
    from course_lib.mpc.runfolder import RunFolder

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--iteration", type=int, required=True)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--every", type=int, default=10, help="check every n-th decision")
    p.add_argument("--set", default="", help="planner changes as JSON, e.g. "
                   '\'{"replan_every": 2}\'')
    p.add_argument("--out", required=True)
    args = p.parse_args()
    torch.set_num_threads(1)
    folder = RunFolder.open(args.run)
    base = folder.config()
    changes = json.loads(args.set) if args.set else {}
    cfg = base.replace(**changes)
    model = DynamicsModel.load(folder.checkpoint_path(args.iteration), device="cpu")
    env = make_env(cfg)
    agent = make_agent(cfg, model, env.action_space, env)
    inner = env
    while not hasattr(inner, "snapshot"):
        inner = inner.env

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
        seed = episode_seed(base.seed + 20_000, args.iteration, "evaluate", i)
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
        closed = realised(rewards, [c["t"] for c in checks], cfg.horizon)
        for c, value in zip(checks, closed, strict=True):
            rows.append({**c, "closed_loop": value, "episode": i,
                         "episode_return": float(rewards.sum())})
        print(f"episode {i}: return {rewards.sum():.2f}", flush=True)
    record = {"run": str(args.run), "iteration": args.iteration, "set": changes,
              "episodes": args.episodes, "horizon": cfg.horizon, **summarise(rows),
              "time": time.strftime("%Y-%m-%d %H:%M:%S")}
    with Path(args.out).open("a") as fh:
        fh.write(json.dumps(record) + "\n")
    print(json.dumps(record), flush=True)


if __name__ == "__main__":
    main()
