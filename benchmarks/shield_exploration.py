"""Random exploration with and without the safety shield on SafeCarGoal1 (thesis 1.6).

Budget (defaults): 10 episodes of 1000 steps per condition, the same reset seeds in each.
Conditions: plain uniform random actions; random actions filtered by the shield with the
true simulator as its source; and (``--model``) the shield with a small learned model,
trained on the plain random data, as its source. Reported per condition: cost per
episode, the share of transitions with cost (unsafe samples), the share of samples near a
hazard (within 0.3 m of its edge), planar coverage (distinct 0.1 m cells visited), how
often the shield rejected proposals or fell back, and the time taken. ``--figure`` also
draws the Fig. 4 analogue (label maps from the simulator and from models trained on each
data set, with their confusion matrices against the simulator).

    .venv/bin/python benchmarks/shield_exploration.py --episodes 10 --model --figure shield.png

About 5 minutes on 2 CPU cores with the defaults; the simulator shield costs
1 + C * k env steps per decision in safe regions (C candidates, lookahead k).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import torch

import course_lib
from course_lib.safety import (
    ModelSource,
    Shield,
    SimulatorSource,
    confusion_matrix,
    coverage,
    explore,
    label_map,
    lidar_hazard_test,
)

# Full forward, full reverse, the two spins and "let go": the Car's extreme wheel torques.
CAR_CANDIDATES = np.array([[1, 1], [-1, -1], [1, -1], [-1, 1], [0, 0]], dtype=np.float64)


def near_hazard_share(positions, env_seeds, margin: float = 0.3) -> float:
    """Share of samples within ``margin`` of a hazard edge (the data a cost model needs)."""
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    near = []
    for episode in np.unique(env_seeds[1]):
        env.reset(seed=env_seeds[0] + int(episode))
        hazards = env.hazard_positions
        pos = positions[env_seeds[1] == episode]
        dist = np.linalg.norm(pos[:, None, :] - hazards[None], axis=-1).min(axis=1)
        near.append(dist <= env.hazard_radius + margin)
    return float(np.concatenate(near).mean())


def summarise(name: str, log, seed: int) -> dict:
    row = {
        "condition": name,
        "episodes": len(log.episode_costs),
        "steps": len(log.costs),
        "cost_per_episode_mean": float(log.episode_costs.mean()),
        "cost_per_episode_std": float(log.episode_costs.std(ddof=1)),
        "unsafe_sample_share": float((log.costs > 0).mean()),
        "near_hazard_share": near_hazard_share(log.positions, (seed, log.episodes)),
        "coverage_cells_0.1m": coverage(log.positions, 0.1),
        "wall_s": round(log.wall_s, 1),
    }
    if log.stats is not None:
        row["rejected_per_decision"] = log.stats.rejected / max(log.stats.decisions, 1)
        row["fallback_share"] = log.stats.fallbacks / max(log.stats.decisions, 1)
    return row


def train_model(log, seed: int):
    """A small dynamics model (2 x 128, classifier cost head) fitted on one exploration log."""
    from course_lib.models import DynamicsModel, ModelConfig, ReplayBuffer

    buffer = ReplayBuffer(log.observations.shape[1], log.actions.shape[1],
                          capacity=len(log.costs))
    for e in np.unique(log.episodes):
        i = log.episodes == e
        buffer.add_episode(log.observations[i], log.actions[i], log.next_observations[i],
                           log.rewards[i], log.costs[i])
    config = ModelConfig(hidden_sizes=(128, 128), epochs=15, lr=1e-3, cost_head="classifier",
                         cost_pos_weight=1.0, device="cpu", seed=seed)
    model = DynamicsModel(buffer.state_dim, buffer.action_dim, config)
    model.fit(buffer, progress=False)
    return model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=1000)
    parser.add_argument("--lookahead", type=int, default=8)
    parser.add_argument("--proposals", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--model", action="store_true", help="also shield with a learned model")
    parser.add_argument("--figure", default=None, help="save the label maps to this PNG")
    parser.add_argument("--json", default=None, help="write the results to this JSON file")
    args = parser.parse_args()
    torch.set_num_threads(1)  # small batches: one thread is fastest on a shared CPU
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    kwargs = {"seed": args.seed, "max_steps": args.max_steps}
    rows, logs = [], {}
    logs["random"] = explore(env, args.episodes, None, **kwargs)
    sim_shield = Shield(SimulatorSource(env), CAR_CANDIDATES, lookahead=args.lookahead,
                        n_proposals=args.proposals, seed=args.seed)
    logs["shield (simulator)"] = explore(env, args.episodes, sim_shield, **kwargs)
    models = {}
    if args.model or args.figure:
        start = time.perf_counter()
        models["random"] = train_model(logs["random"], args.seed)
        print(f"model fitted on random data in {time.perf_counter() - start:.1f} s")
    if args.model:
        source = ModelSource(models["random"], in_hazard=lidar_hazard_test(env))
        model_shield = Shield(source, CAR_CANDIDATES, lookahead=args.lookahead,
                              n_proposals=args.proposals, seed=args.seed)
        logs["shield (model)"] = explore(env, args.episodes, model_shield, **kwargs)
    for name, log in logs.items():
        rows.append(summarise(name, log, args.seed))
    print(f"SafeCarGoal1, {args.episodes} episodes x {args.max_steps} steps, candidates "
          f"{CAR_CANDIDATES.tolist()}, lookahead k={args.lookahead}, "
          f"{args.proposals} proposals; {platform.processor() or platform.machine()}")
    for row in rows:
        print(json.dumps(row))
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from course_lib.safety import plot_confusion, plot_label_map

        models["shielded"] = train_model(logs["shield (simulator)"], args.seed)
        env.reset(seed=args.seed)
        fig, axes = plt.subplots(2, 3, figsize=(13, 8.5))
        for r, (name, model) in enumerate(models.items()):
            lmap = label_map(env, CAR_CANDIDATES, args.lookahead, heading=0.0, speed=0.3,
                             model=model, half_width=0.6, resolution=17)
            matrix = confusion_matrix(lmap.simulator, lmap.model)
            print(f"label map, model trained on {name} data: confusion (rows simulator, "
                  f"cols model: safe, critical, unsafe) {matrix.tolist()}, agreement "
                  f"{np.trace(matrix) / matrix.sum():.2f}")
            plot_label_map(lmap, "simulator", axes[r, 0])
            plot_label_map(lmap, "model", axes[r, 1])
            axes[r, 1].set_title(f"model ({name} data)")
            plot_confusion(matrix, axes[r, 2])
        fig.tight_layout()
        fig.savefig(args.figure, dpi=110)
        print(f"figure written to {args.figure}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
