"""Env steps per second (random actions, resets excluded) and reset time, both robots.

Reference (docs/goal1.md, Safety-Gymnasium 1.0.0 on a 2-core machine): about
1,000 Car and 1,650 Point steps/s, 1.2 s per reset. Target: >= 4,000 Car steps/s, reset < 5 ms.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import mujoco
import numpy as np

import course_lib


def bench(env_id: str, steps: int, resets: int, repeats: int = 3) -> dict:
    env = course_lib.make(env_id)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, 2))
    best_step = np.inf
    for _ in range(repeats):
        env.reset(seed=0)
        elapsed = 0.0
        for i in range(steps):
            t = time.perf_counter()
            out = env.step(actions[i])
            elapsed += time.perf_counter() - t
            if out[4]:
                env.reset()  # not timed
        best_step = min(best_step, elapsed)
    # Physics alone over the same actions, for the split.
    env.reset(seed=0)
    t = time.perf_counter()
    for i in range(steps):
        env.data.ctrl[:] = actions[i]
        mujoco.mj_step(env.model, env.data, nstep=10)
    physics = time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(resets):
        env.reset()
    reset = (time.perf_counter() - t) / resets
    return {"env": env_id, "steps_per_s": steps / best_step, "us_per_step": 1e6 * best_step / steps,
            "physics_us_per_step": 1e6 * physics / steps, "reset_ms": 1e3 * reset}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--resets", type=int, default=500)
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"mujoco {mujoco.__version__}, numpy {np.__version__}")
    for env_id in ("course_lib/SafeCarGoal1-v0", "course_lib/SafePointGoal1-v0"):
        r = bench(env_id, args.steps, args.resets)
        print(f"{r['env']:32s} {r['steps_per_s']:8.0f} steps/s  ({r['us_per_step']:.0f} us/step, "
              f"physics {r['physics_us_per_step']:.0f} us)  reset {r['reset_ms']:.2f} ms")


if __name__ == "__main__":
    main()
