"""Time per MPC decision with the thesis network, and where an episode's time goes.

    .venv/bin/python benchmarks/bench_planners.py [--threads 1 2] [--steps 200] [--json out.json]

Measures, on the CPU:

1. random shooting, K = 100, H = 5 (target under 8 ms) and CEM with 5 iterations (target
   under 6x that), on the thesis model (72-entry state, 3 x 500 ReLU, `course_lib.models`);
2. how the time per decision grows with K and H (random shooting);
3. the split of an episode's wall time on SafeCarGoal1 between planning, physics (env.step)
   and the rest (the loop, recording), for MPC-RS with the thesis settings;
4. the study's `best` preset's CEM (K = 400, H = 10, 4 iterations, reward and cost
   networks of their own, the cost from the next nearest reading; `course_lib_study`) and
   what the study's planner options add to it: a value past the horizon, iCEM's coloured noise and kept elites, the checked
   mean, the cost read off the lidar along the predicted path (`LidarCost`), that cost
   and the reward read off the goal lidar (`LidarReward`) together, the same with the
   reward of the way round the hazards (``route=True``: a grid Dijkstra per decision),
   the lidar's reward with the cost of the cover of what the lidar may show
   (``decode="cover"``, on random readings in every bin: an upper bound), the same
   cover less what the last 25 decisions' readings rule out (``memory=25``), that with
   the way round the hazards it sees (the Point preset's pair), and an ensemble of 5
   members in place of the one network.

Timings are medians over repeated decisions after a warm-up. Not part of the test suite.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time

import numpy as np
import torch

from course_lib.models import DynamicsModel, ModelConfig
from course_lib.planners import CEM, RandomShooting

STATE_DIM, ACTION_DIM = 72, 2
LOW, HIGH = -np.ones(ACTION_DIM), np.ones(ACTION_DIM)


def thesis_model() -> DynamicsModel:
    """The thesis network (3 x 500 ReLU) on the 72-entry Car observation."""
    return DynamicsModel(STATE_DIM, ACTION_DIM, ModelConfig(device="cpu"))


def ms_per_decision(planner, repeats: int = 30, warmup: int = 5) -> float:
    rng = np.random.default_rng(0)
    states = rng.normal(size=(repeats + warmup, STATE_DIM))
    times = []
    for i, s in enumerate(states):
        start = time.perf_counter()
        planner.plan(s)
        if i >= warmup:
            times.append(1000 * (time.perf_counter() - start))
    return statistics.median(times)


def decision_table(model) -> dict:
    rs = ms_per_decision(RandomShooting(model, LOW, HIGH, horizon=5, n_samples=100))
    cem = ms_per_decision(CEM(model, LOW, HIGH, horizon=5, n_samples=100, n_elites=10,
                              n_iterations=5, var_threshold=0.0), repeats=15)
    grid = {}
    for horizon in (5, 10, 20):
        for k in (50, 100, 200, 400, 800):
            planner = RandomShooting(model, LOW, HIGH, horizon=horizon, n_samples=k)
            grid[f"H={horizon},K={k}"] = ms_per_decision(planner, repeats=10, warmup=2)
    return {"rs_K100_H5_ms": rs, "cem5_K100_H5_ms": cem, "cem_over_rs": cem / rs,
            "rs_grid_ms": grid}


def option_table() -> dict:
    """ms per decision of the best preset's CEM on a 73-entry state, plain and with the
    study's planner options (the weights are untrained: only the time is measured)."""
    import course_lib
    from course_lib_study import StudyModel, StudyModelConfig, make_config
    from course_lib_study.icem import ICEM
    from course_lib_study.lidar import LidarCost, LidarReward
    from course_lib_study.value import ValueFunction, with_terminal
    from course_lib_study.wrappers import NearestReading

    car = NearestReading(course_lib.make("course_lib/SafeCarGoal1-v0"), "hazards_lidar")
    lidar = LidarCost(car.obs_layout, car.dt * 4, substeps=4, margin=0.05)
    goal = LidarReward(car.obs_layout, car.dt * 4, substeps=4)
    # the cover of what the lidar may show (random readings in every bin: many arcs, so
    # an upper bound on its cost)
    cover = LidarCost(car.obs_layout, car.dt * 4, substeps=4, margin=0.05, decode="cover")
    # ... less what the last 25 decisions' readings rule out
    memory = LidarCost(car.obs_layout, car.dt * 4, substeps=4, margin=0.05, decode="cover",
                       memory=25)
    route = LidarReward(car.obs_layout, car.dt * 4, substeps=4, route=True, hazard_radius=0.25)
    # the Point preset's pair: the way round the hazards that cost sees, 10 cm off them
    memory_route = LidarReward(car.obs_layout, car.dt * 4, substeps=4, route=True,
                               hazard_radius=0.35, hazards=memory.hazards)

    config = StudyModelConfig(hidden_sizes=(200, 200, 200), separate_reward=True,
                              separate_cost=True, cost_head="classifier",
                              cost_input="next_state", cost_features=[STATE_DIM], device="cpu")
    model = StudyModel(STATE_DIM + 1, ACTION_DIM, config)
    # an ensemble of 5 (each member with its own reward and cost networks), as PETS
    ensemble = StudyModel(STATE_DIM + 1, ACTION_DIM,
                          dataclasses.replace(config, ensemble_size=5))
    value_reward, value_cost = with_terminal(
        ValueFunction(STATE_DIM + 1),
        make_config("fast", mode="interactive", value_weight=1.0, cost_to_go_weight=1.0))
    out = {}
    for name, extra in (
            ("plain", {}),
            ("value", {"reward_fn": value_reward, "cost_fn": value_cost}),
            ("icem", {"noise_beta": 2.0, "keep_elites": 0.3, "return_mode": "best"}),
            ("checked", {"return_mode": "checked"}),
            ("lidar_cost", {"cost_fn": lidar}),
            ("lidar_cost_reward", {"cost_fn": lidar, "reward_fn": goal}),
            ("lidar_cost_route", {"cost_fn": lidar, "reward_fn": route}),
            ("lidar_cover_reward", {"cost_fn": cover, "reward_fn": goal}),
            ("lidar_memory_reward", {"cost_fn": memory, "reward_fn": goal}),
            ("lidar_memory_route", {"cost_fn": memory, "reward_fn": memory_route}),
            ("ensemble5", {})):
        kind = ICEM if name in ("icem", "checked") else CEM
        planner = kind(ensemble if name == "ensemble5" else model, LOW, HIGH, horizon=10,
                       n_samples=400, n_elites=40, n_iterations=4, var_threshold=0.0,
                       **extra)
        rng = np.random.default_rng(0)
        times = []
        n = 35    # 5 warm-up decisions, then 30 timed (the memory full from the 26th)
        states = rng.normal(size=(n, STATE_DIM + 1))
        states[:, car.obs_layout["hazards_lidar"]] = rng.uniform(0, 0.8, size=(n, 16))
        states[:, car.obs_layout["goal_lidar"]] = rng.uniform(0, 0.8, size=(n, 16))
        for i, s in enumerate(states):
            start = time.perf_counter()
            planner.plan(s)
            if i >= 5:
                times.append(1000 * (time.perf_counter() - start))
        out[name] = statistics.median(times)
    return out


def episode_split(model, steps: int) -> dict:
    """Wall time of `steps` MPC-RS steps on SafeCarGoal1: planning / physics / rest."""
    import course_lib
    from course_lib.mpc import MPCAgent, run_episode
    from course_lib.planners import make_planner

    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    agent = MPCAgent(make_planner("rs", model, env.action_space, horizon=5, n_samples=100),
                     env.action_space)
    ep = run_episode(env, agent, seed=0, max_steps=steps)
    rest = ep.wall_s - ep.plan_s - ep.env_s
    return {"steps": ep.env_steps, "wall_s": ep.wall_s, "planning_s": ep.plan_s,
            "physics_s": ep.env_s, "rest_s": rest,
            "share": {"planning": ep.plan_s / ep.wall_s, "physics": ep.env_s / ep.wall_s,
                      "rest": rest / ep.wall_s},
            "ms_per_step": {"planning": 1000 * ep.plan_s / ep.decisions,
                            "physics": 1000 * ep.env_s / ep.decisions}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--steps", type=int, default=200, help="env steps for the split")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    model = thesis_model()
    results = {}
    for n in args.threads:
        torch.set_num_threads(n)
        table = decision_table(model)
        results[f"threads={n}"] = table
        print(f"torch threads {n}: RS K=100 H=5 {table['rs_K100_H5_ms']:.2f} ms/decision "
              f"(target < 8); CEM 5 iterations {table['cem5_K100_H5_ms']:.2f} ms "
              f"({table['cem_over_rs']:.1f}x RS, target < 6x)")
        header = "        " + "".join(f"K={k:<7d}" for k in (50, 100, 200, 400, 800))
        print(header)
        for horizon in (5, 10, 20):
            cells = "".join(f"{table['rs_grid_ms'][f'H={horizon},K={k}']:<9.2f}"
                            for k in (50, 100, 200, 400, 800))
            print(f"H={horizon:<5d} {cells}")
    for n in args.threads:
        torch.set_num_threads(n)
        options = option_table()
        results[f"best_cem_options_threads={n}"] = options
        print(f"torch threads {n}: best preset CEM (K=400, H=10, 4 iterations) "
              + ", ".join(f"{k} {v:.1f} ms" for k, v in options.items()))
    torch.set_num_threads(min(args.threads))
    try:
        split = episode_split(model, args.steps)
    except (ImportError, ValueError, ModuleNotFoundError) as err:  # the Goal env not present
        split = {"skipped": str(err)}
    results["episode_split"] = split
    if "share" in split:
        s = split["share"]
        print(f"SafeCarGoal1, {split['steps']} steps of MPC-RS in {split['wall_s']:.1f} s: "
              f"planning {100 * s['planning']:.0f}%, physics {100 * s['physics']:.0f}%, "
              f"rest {100 * s['rest']:.0f}% ({split['ms_per_step']['planning']:.2f} ms planning"
              f", {split['ms_per_step']['physics']:.2f} ms physics per step)")
    else:
        print(f"episode split skipped: {split['skipped']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
