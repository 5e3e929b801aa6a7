"""Goal env steps per second against MuJoCo's physics alone, side by side in one process.

For each robot: chunks of env steps (random actions) alternate with chunks of bare
``mujoco.mj_step(model, data, nstep=10)`` on the env's own model and data with the same
actions; each side's time is the median over its chunks, and the ratio physics-only / env
time is what the env's own work (action check, the forward pass that reads the sensors,
lidars, reward, cost) leaves of the physics' speed. The floor stays MuJoCo's default
``mj_step``, sensors included, although the env's own physics steps skip the sensors (it
reads only those of its final forward pass, and sensors never act on the dynamics): that
saving is the env's, as are its other ones. Then the same for N copies at once:
`make_vector` (physics on MuJoCo's thread pool, the rest batched) on 1 and on 2 threads,
and Gymnasium's AsyncVectorEnv with one process per core, each against as many bare copies
stepped in a loop, and 2 threads against 1 directly. Wall time and this process's CPU
time are both shown (CPU time is less disturbed by other processes, but counts every
thread's work, so it shows no parallel speed-up; AsyncVectorEnv's processes are not in it).
The load average is printed too.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_env.py [--vector 16]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import gymnasium
import numpy as np

import course_lib
from course_lib.envs.mj import mujoco
from course_lib.envs.vector import make_vector

FRAME_SKIP = 10
ROBOTS = ("course_lib/SafeCarGoal1-v0", "course_lib/SafePointGoal1-v0")


def _clock():
    return time.perf_counter(), time.process_time()


def _alternate(run_env, run_floor, chunks: int) -> tuple[list, list]:
    """Median (wall, CPU) seconds of run_env() and run_floor(), alternated chunk by chunk."""
    times: dict[str, list] = {"env": [], "floor": []}
    for _ in range(chunks):
        for key, run in (("env", run_env), ("floor", run_floor)):
            wall, cpu = _clock()
            run()
            times[key].append((time.perf_counter() - wall, time.process_time() - cpu))
    return [[statistics.median(t[i] for t in times[k]) for i in (0, 1)] for k in ("env", "floor")]


def side_by_side(env_id: str, chunk: int, chunks: int, n: int = 1, kind: str = "env") -> dict:
    """One env (kind "env"), n in make_vector (kind "vector1"/"vector2": that many threads)
    or in AsyncVectorEnv (kind "async"), against n bare copies' physics in a loop."""
    if kind == "env":
        venv = course_lib.make(env_id)
        envs = [venv]
    elif kind == "async":
        venv = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make(env_id)] * n,
                                               autoreset_mode="SameStep")
        envs = [course_lib.make(env_id) for _ in range(n)]
    else:
        venv = make_vector(env_id, n, nthread=int(kind[-1]))
        envs = venv.envs
    nu = envs[0].action_space.shape[0]
    actions = np.random.default_rng(0).uniform(-1, 1, (chunk, n, nu))
    venv.reset(seed=0)
    for e in envs:
        e.reset(seed=0)

    def run_env():
        if kind != "env":
            for a in actions:
                venv.step(a)  # resets itself at an episode's end (in the timing: rare)
            return
        for a in actions:
            if venv.step(a[0])[4]:
                venv.reset()

    def run_floor():
        for a in actions:
            for e, ai in zip(envs, a, strict=True):
                e.data.ctrl[:] = ai
                mujoco.mj_step(e.model, e.data, nstep=FRAME_SKIP)

    env_t, floor_t = _alternate(run_env, run_floor, chunks)
    venv.close()
    return {"env": env_id, "kind": kind, "n": n, "env_us": 1e6 * env_t[0] / (chunk * n),
            "physics_us": 1e6 * floor_t[0] / (chunk * n), "ratio_wall": floor_t[0] / env_t[0],
            "ratio_cpu": floor_t[1] / env_t[1] if kind != "async" else float("nan")}


def thread_speedup(env_id: str, n: int, chunk: int, chunks: int) -> float:
    """Wall-time steps per second of make_vector on 2 threads over 1 thread, chunks alternated
    (a ratio of medians): what the second core adds when it is free."""
    actions = np.random.default_rng(0).uniform(-1, 1, (chunk, n, 2))
    venvs = {k: make_vector(env_id, n, nthread=k) for k in (1, 2)}
    times: dict[int, list] = {1: [], 2: []}
    for venv in venvs.values():
        venv.reset(seed=0)
    for _ in range(chunks):
        for k, venv in venvs.items():
            wall = time.perf_counter()
            for a in actions:
                venv.step(a)
            times[k].append(time.perf_counter() - wall)
    return statistics.median(times[1]) / statistics.median(times[2])


def reset_ms(env_id: str) -> float:
    env = course_lib.make(env_id)
    t = time.perf_counter()
    for _ in range(200):
        env.reset()
    return 1e3 * (time.perf_counter() - t) / 200


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--chunk", type=int, default=500, help="steps per timed chunk")
    parser.add_argument("--chunks", type=int, default=9, help="chunks per side")
    parser.add_argument("--vector", type=int, default=16, help="copies for the vector forms "
                        "(0: skip them)")
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"mujoco {mujoco.__version__}, numpy {np.__version__}; "
          f"load average {os.getloadavg()[0]:.2f}")
    kinds = [("env", 1)] + ([(k, args.vector) for k in ("vector1", "vector2", "async")]
                            if args.vector else [])
    for env_id in ROBOTS:
        for kind, n in kinds:
            n = min(n, os.cpu_count() or 1) if kind == "async" else n  # a process per core
            chunk = args.chunk if kind == "env" else max(1, args.chunk // n)
            r = side_by_side(env_id, chunk, args.chunks, n, kind)
            print(f"{env_id[11:]:18s} {kind:8s} x{n:<2d} env {1e6 / r['env_us']:6.0f} steps/s "
                  f"({r['env_us']:5.1f} us)  physics only {1e6 / r['physics_us']:6.0f} steps/s "
                  f"({r['physics_us']:5.1f} us)  ratio {r['ratio_wall']:.2f} "
                  f"(CPU time {r['ratio_cpu']:.2f})", flush=True)
        if args.vector:
            speedup = thread_speedup(env_id, args.vector, max(1, args.chunk // args.vector),
                                     2 * args.chunks)
            print(f"{env_id[11:]:18s} vector x{args.vector}: 2 threads step {speedup:.2f} times "
                  "as fast as 1 (wall time)")
        print(f"{env_id[11:]:18s} reset {reset_ms(env_id):.2f} ms")
    print(f"# load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
