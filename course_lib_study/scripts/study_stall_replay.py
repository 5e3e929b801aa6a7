"""Replay single lever-table episodes of one saved model under planner settings, and say
how the robot moved (why the Point stalls).

For each ``--set`` and episode index (the lever tables' episode seeds, as
`course_lib_study.scripts.planner_probe` plays them) it plays the
episode and records per decision the true pose, the goal, the chosen plan's reckoned
path and the lidar cost's hazard points. One JSON line per episode and setting goes to
``--out``: return, cost, goals, the distance to the goal at the end, how far the robot
drove, and how the chosen plans' path length splits over the first, middle and last
third of the horizon (a plan that waits scores as one that goes when the reward only
counts where it ends). With ``--keep DIR`` the per-decision record is saved as
``DIR/<run>_e<index>_<n>.npz`` (n the setting's place in the command) for plots.

    python -m course_lib_study.scripts.study_stall_replay runs/study/point_model1_s0 \\
        --episodes 0 2 --out runs/study/stall_replays.jsonl \\
        --set reward_source=lidar,lidar_heading=magnetometer,lidar_decode=cover \\
        --set reward_source=lidar,lidar_heading=magnetometer,lidar_decode=cover,horizon=30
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.study_stall_replay",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run")
    p.add_argument("--iteration", type=int, default=1)
    p.add_argument("--episodes", type=int, nargs="+", required=True)
    p.add_argument("--set", action="append", required=True, help="k=v,k=v (one setting)")
    p.add_argument("--out", required=True)
    p.add_argument("--keep", default=None)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    folder, base = open_run(args.run)
    model, _ = load_model(folder, base, args.iteration)
    for n, setting in enumerate(args.set):
        cfg = base.replace(**parse_settings(setting))
        env = cfg.make_env()
        agent = cfg.make_agent(model, env)
        planner = agent.planner
        inner = inner_env(env, "hazard_positions")
        for index in args.episodes:
            seed = lever_seed(base.seed, args.iteration, index)
            obs, _ = env.reset(seed=seed)
            agent.reset(seed=seed)
            rec = {k: [] for k in ("pos", "yaw", "goal", "reward", "cost", "path", "points")}
            goals = 0
            while True:
                pos, yaw = inner.robot_pos.copy(), float(inner.robot_yaw)
                state = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
                action, info = planner.plan(obs)
                chosen = torch.as_tensor(info.chosen, dtype=torch.float32)[None]
                roll = rollout(planner.model, state, chosen, keep_states=True)
                reckoner = planner.cost_fn or planner.reward_fn
                with torch.no_grad():
                    path = reckoner.path(roll.states[:1])[0, 0].numpy()
                    seen = (planner.cost_fn.hazards(state).numpy()
                            if hasattr(planner.cost_fn, "hazards") else np.zeros((0, 2)))
                rec["pos"].append(pos)
                rec["yaw"].append(yaw)
                rec["goal"].append(inner.goal_position.copy())
                rec["path"].append(to_world(path, pos, yaw))
                rec["points"].append(to_world(seen, pos, yaw) if len(seen) else seen)
                obs, reward, cost, terminated, truncated, step_info = env.step(action)
                goals += int(step_info.get("goal_met", 0))
                rec["reward"].append(float(reward))
                rec["cost"].append(float(cost))
                if terminated or truncated:
                    break
            pos = np.array(rec["pos"])
            thirds = []
            for t, path in enumerate(rec["path"]):
                steps = np.linalg.norm(np.diff(np.vstack([pos[t][None], path]), axis=0), axis=1)
                k = len(steps)
                thirds.append([steps[:k // 3].sum(), steps[k // 3:2 * k // 3].sum(),
                               steps[2 * k // 3:].sum()])
            line = {"run": Path(args.run).name, "iteration": args.iteration,
                    "set": parse_settings(setting), "episode": index,
                    "return": float(sum(rec["reward"])), "cost": float(sum(rec["cost"])),
                    "goals": goals,
                    "end_to_goal": float(np.linalg.norm(rec["goal"][-1] - pos[-1])),
                    "driven": float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum()),
                    "plan_thirds": np.mean(thirds, axis=0).round(4).tolist()}
            print(json.dumps(line), flush=True)
            append_line(args.out, line)
            if args.keep:
                keep = Path(args.keep)
                keep.mkdir(parents=True, exist_ok=True)
                points = np.empty(len(rec["points"]), dtype=object)
                points[:] = rec["points"]
                np.savez_compressed(keep / f"{Path(args.run).name}_e{index}_{n}.npz",
                                    hazards=inner.hazard_positions, pos=pos,
                                    yaw=np.array(rec["yaw"]), goal=np.array(rec["goal"]),
                                    reward=np.array(rec["reward"]), cost=np.array(rec["cost"]),
                                    path=np.array(rec["path"]), points=points)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
