"""The Meshcat view's costs: per-frame update of the live Car, recording and exporting a
1000-step episode, and the HTML's size (target: under 3 MB for 1000 steps).

    .venv/bin/python benchmarks/bench_meshcat.py [--frames 500] [--steps 1000]

The live update is timed with the server running and no browser attached (the server
forwards to browsers asynchronously, so one attached adds little to the kernel's side).
"""

from __future__ import annotations

import argparse
import gzip
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

import course_lib
from course_lib.viz.meshcat_server import MeshcatServer
from course_lib.viz.meshcat_viewer import MeshcatViewer
from course_lib.viz.recording import record_episode


def bench_update(frames: int) -> dict:
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    with MeshcatServer(web_port=7400, zmq_port=6400) as server, \
            MeshcatViewer(env, server=server) as viewer:
        times = []
        for _ in range(frames):
            env.step(rng.uniform(-1, 1, 2))
            start = time.perf_counter()
            viewer.update(env)
            times.append(time.perf_counter() - start)
        futures = rng.normal(size=(100, 5, 2))  # K = 100, H = 5
        start = time.perf_counter()
        for _ in range(20):
            viewer.show_futures(futures)
        futures_ms = (time.perf_counter() - start) / 20 * 1e3
    ms = np.asarray(times) * 1e3
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
            "futures_ms": futures_ms, "bodies": int(len(viewer.scene.moving_bodies))}


def bench_record(steps: int) -> dict:
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, 2))
    env_s = time.perf_counter() - start
    start = time.perf_counter()
    rec = record_episode(env, "random", steps=steps, seed=0)
    record_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        path = rec.save(Path(tmp) / "car.html")
        save_s = time.perf_counter() - start
        size = path.stat().st_size
        gz = len(gzip.compress(path.read_bytes()))
    return {"steps": rec.steps, "env_only_s": env_s, "record_s": record_s, "save_s": save_s,
            "html_mb": size / 1e6, "gzip_mb": gz / 1e6}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=500)
    parser.add_argument("--steps", type=int, default=1000)
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    u = bench_update(args.frames)
    print(f"live update, Car ({u['bodies']} moving bodies, changed ones sent): median "
          f"{u['median_ms']:.2f} ms, p95 {u['p95_ms']:.2f} ms per frame; futures overlay "
          f"(K=100, H=5): {u['futures_ms']:.2f} ms")
    r = bench_record(args.steps)
    print(f"record {r['steps']} steps: {r['record_s']:.2f} s (env stepping alone "
          f"{r['env_only_s']:.2f} s), write HTML {r['save_s'] * 1e3:.0f} ms; size "
          f"{r['html_mb']:.2f} MB ({r['gzip_mb']:.2f} MB gzipped); target < 3 MB: "
          f"{'met' if r['html_mb'] < 3 else 'MISSED'}")


if __name__ == "__main__":
    main()
