"""Which cost model sees the hazards the planner drives into? (the on-policy cost gap)

Every variant is trained on the same random-action data (iteration 1 of a run folder) and
tested twice: on held-out random data (the test split of the fit) and on the planner's own
trajectories (that run's MPC episodes of iteration 2, which no variant has seen). Recall
and precision at probability 0.5, and the mean predicted probability on the unsafe steps.
For the next-state variants the cost net g is also applied to the true next state, which
separates g's own error from the dynamics model's. The results are the study page's
"Which cost model sees the hazards" table (docs/results.md).

    python -m course_lib_study.scripts.study_cost_models runs/study/car_heads_s0 \\
        --out docs/runs/study/cost_models.json          # about 3 minutes on one core
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

import course_lib
from course_lib.models import ReplayBuffer
from course_lib.models.data import split_by_episode, split_indices
from course_lib.models.training import as_transitions
from course_lib.mpc.runfolder import RunFolder, atomic_write_json
from course_lib_study.model import StudyModel, StudyModelConfig
from course_lib_study.scripts.shared import open_run


def variants(lidar: tuple[int, ...], motion: tuple[int, ...], nearest: int) -> dict[str, dict]:
    """The cost models compared; ``nearest`` is the index the appended nearest-hazard
    reading gets (the raw observation's width: 72 on the Car)."""
    nxt = {"separate_reward": True, "cost_input": "next_state"}
    feats = {"separate_reward": True, "cost_input": "state_features"}
    return {
        # obs_nearest: the state gains the largest hazard bin as its own entry
        "g(next nearest hazard), state + nearest": {**nxt, "cost_features": (nearest,),
                                                    "nearest": True},
        "h(nearest hazard, a), state + nearest": {**feats, "cost_features": (nearest,),
                                                  "nearest": True},
        "h(hazard lidar, a)": {**feats, "cost_features": lidar},
        "h(hazard lidar, velocity, gyro, a)": {**feats, "cost_features": lidar + motion},
        "shared network (cost 1 of 74 targets)": {},
        "own cost network on (s, a)": {"separate_cost": True, "separate_reward": True},
        "g(next state), all entries": nxt,
        "g(next hazard lidar)": {**nxt, "cost_features": lidar},
        "g(next hazard lidar), rotations": {**nxt, "cost_features": lidar,
                                             "cost_rotations": True},
        "g(next hazard lidar), rotations, 60 epochs": {**nxt, "cost_features": lidar,
                                                        "cost_rotations": True, "epochs": 60},
    }


def load(folder: RunFolder, iteration: int, phase: str) -> dict[str, np.ndarray]:
    parts = [folder.load_episode(iteration, phase, i)[1]
             for i in range(folder.count(iteration, phase))]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def with_nearest(d: dict, lidar: tuple[int, ...]) -> dict:
    """The transitions as `NearestReading` would have given them: states and next states
    with their largest hazard bin appended."""
    idx = list(lidar)
    out = dict(d)
    for key in ("states", "next_states"):
        out[key] = np.concatenate([d[key], d[key][:, idx].max(1, keepdims=True)], 1)
    return out


def lidar_rmse(model, d: dict, lidar: tuple[int, ...], nearest: int) -> dict:
    """One-step RMSE of the predicted hazard lidar: every bin, and the largest bin (the
    one that decides the cost), with the same for "no change" as the yardstick."""
    pred, _, _ = model.predict_numpy(d["states"], d["actions"])
    idx = list(lidar)
    true, now, pred = d["next_states"][:, idx], d["states"][:, idx], pred[:, idx]
    def err(a, b):
        return float(np.sqrt(np.mean((a - b) ** 2)))
    out = {"bins": err(pred, true), "largest_bin": err(pred.max(1), true.max(1)),
           "no_change_bins": err(now, true), "no_change_largest_bin": err(now.max(1),
                                                                            true.max(1))}
    if model.state_dim > nearest:  # the nearest reading predicted as an entry of its own
        full, _, _ = model.predict_numpy(d["states"], d["actions"])
        out["nearest_entry"] = err(full[:, nearest], d["next_states"][:, nearest])
    return out


def scores(pred: np.ndarray, cost: np.ndarray) -> dict:
    unsafe, flagged = cost > 0, pred > 0.5
    return {"recall": float(flagged[unsafe].mean()) if unsafe.any() else 0.0,
            "precision": float(unsafe[flagged].mean()) if flagged.any() else 0.0,
            "mean_p_unsafe": float(pred[unsafe].mean()) if unsafe.any() else 0.0}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m course_lib_study.scripts.study_cost_models",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run")
    p.add_argument("--out", required=True)
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--test-split", default="rows", choices=("rows", "episodes"),
                   help="episodes: hold out whole random episodes, and record the held-out "
                   "scores as heldout_random_episodes next to the row split's")
    p.add_argument("--only", nargs="*", default=None, help="variants whose name holds one "
                   "of these words (default: all)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    folder, cfg = open_run(args.run)
    if cfg.study.obs_nearest:
        raise ValueError(f"run: {args.run} was run with obs_nearest={cfg.study.obs_nearest!r}; "
                         "expected a run on the raw observation (the nearest variants "
                         "append the reading themselves)")
    env = course_lib.make(cfg.env_id)
    part = env.obs_layout["hazards_lidar"]
    lidar = tuple(range(part.start, part.stop))
    nearest = env.observation_space.shape[0]  # where obs_nearest puts the reading
    motion = tuple(i for key in ("velocimeter", "gyro")
                   for i in range(env.obs_layout[key].start, env.obs_layout[key].stop))
    random = load(folder, 1, "random")
    onpolicy = load(folder, 2, "mpc")
    buf = ReplayBuffer(random["states"].shape[1], random["actions"].shape[1],
                       capacity=len(random["costs"]))
    buf.add_episode(**random, iteration=1)
    random_n, onpolicy_n = with_nearest(random, lidar), with_nearest(onpolicy, lidar)
    nbuf = ReplayBuffer(buf.state_dim + 1, buf.action_dim, capacity=len(random["costs"]))
    nbuf.add_episode(**random_n, iteration=1)
    rule = onpolicy["next_states"][:, lidar].max(1) > 1 - env.hazard_radius / 3.0
    vel = env.obs_layout["velocimeter"]
    speed = slice(vel.start, vel.start + 2)  # planar speed in the body frame
    out = {"run": str(args.run), "action_repeat": cfg.loop.action_repeat,
           "random_rows": int(len(random["costs"])), "onpolicy_rows": int(len(onpolicy["costs"])),
           "onpolicy_unsafe": int((onpolicy["costs"] > 0).sum()),
           "lidar_rule_onpolicy": scores(rule.astype(float), onpolicy["costs"]),
           # the costly planner steps that start inside a hazard already
           "onpolicy_unsafe_start_inside": float(
               (onpolicy["states"][onpolicy["costs"] > 0][:, lidar].max(1)
                > 1 - env.hazard_radius / 3.0).mean()),
           "mean_speed": {name: float(np.linalg.norm(d["states"][:, speed], axis=1).mean())
                          for name, d in (("random", random), ("onpolicy", onpolicy))},
           "variants": []}
    for name, extra in variants(lidar, motion, nearest).items():
        if args.only and not any(word in name for word in args.only):
            continue
        base = {"hidden_sizes": tuple(cfg.model.hidden_sizes), "lr": cfg.model.lr,
                "epochs": args.epochs,
                "cost_head": "classifier", "cost_pos_weight": 5.0, "device": "cpu",
                "seed": args.seed, "test_split": args.test_split}
        extra = dict(extra)
        near = extra.pop("nearest", False)
        data, onp = (nbuf, onpolicy_n) if near else (buf, onpolicy)
        model = StudyModel(data.state_dim, data.action_dim,
                           StudyModelConfig(**{**base, **extra}))
        start = time.perf_counter()
        curve = model.fit(data, progress=False)
        _, _, pred = model.predict_numpy(onp["states"], onp["actions"])
        row = {"variant": name, "settings": {k: (list(v) if isinstance(v, tuple) else v)
                                             for k, v in extra.items() if k != "cost_features"},
               "fit_s": time.perf_counter() - start,
               ("heldout_random" if args.test_split == "rows" else
                "heldout_random_episodes"): {"recall": curve.cost_recall[-1],
                                             "precision": curve.cost_precision[-1]},
               "onpolicy": scores(pred, onpolicy["costs"])}
        if model.cost_net is None and not near:  # does it read the goal lidar?
            goal = env.obs_layout["goal_lidar"]
            swapped = onp["states"].copy()
            swapped[:, goal] = random["states"][:, goal].mean(0)
            _, _, p_swap = model.predict_numpy(swapped, onp["actions"])
            row["onpolicy_goal_lidar_at_random_mean"] = scores(p_swap, onp["costs"])
        # the dynamics' one-step error on the hazard lidar (all bins, the largest bin),
        # held out and on-policy, against predicting no change at all
        split = (split_indices(len(buf), 0.2, args.seed) if args.test_split == "rows" else
                 split_by_episode(as_transitions(buf).episodes, 0.2, args.seed))
        rnd = random_n if near else random
        held = {k: rnd[k][split[1]] for k in ("states", "actions", "next_states")}
        row["lidar_rmse_" + args.test_split] = {
            where: lidar_rmse(model, d, lidar, nearest) for where, d in (("heldout", held),
                                                                ("onpolicy", onp))}
        if model.cost_net is not None and model.config.cost_input == "next_state":
            with torch.no_grad():
                z = model.cost_net(model.cost_inputs(torch.from_numpy(onp["next_states"])))
            row["onpolicy_true_next_state"] = scores(torch.sigmoid(z[:, 0]).numpy(),
                                                     onpolicy["costs"])
        out["variants"].append(row)
        print(json.dumps(row), flush=True)
    previous = Path(args.out)
    merge = args.only or args.test_split == "episodes"
    if merge and previous.exists():  # keep the variants not run again this time
        kept = {v["variant"]: v for v in json.loads(previous.read_text())["variants"]}
        for v in out["variants"]:  # an episode-split pass only adds its held-out scores
            old = kept.get(v["variant"])
            if old is None:
                kept[v["variant"]] = v
            elif args.test_split == "rows":
                kept[v["variant"]] = {**old, **v}
            else:
                kept[v["variant"]] = {**old, "heldout_random_episodes":
                                      v["heldout_random_episodes"],
                                      "lidar_rmse_episodes": v["lidar_rmse_episodes"]}
        order = list(variants(lidar, motion, nearest))
        out["variants"] = sorted(kept.values(), key=lambda v: order.index(v["variant"])
                                 if v["variant"] in order else len(order))
    atomic_write_json(args.out, out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
