"""Speed and memory of the learned model (thesis 3.4 network); prints numbers, not a test.

    python benchmarks/bench_training.py [--samples 20000] [--epochs 2]

1. Training throughput of the thesis network (72-entry state, 2 actions, 3 x 500 ReLU,
   Adam lr 1e-4, batch 128, MSE) through `DynamicsModel.fit`, against a bare PyTorch loop
   doing the same forward / backward / Adam steps on pre-made tensors.
2. `predict` latency for N = 100 and N = 1000 (single net and an ensemble of 5), and one
   random-shooting decision (K = 100, H = 5: five predict calls).
3. Memory of a 1,000,000-transition replay buffer.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import psutil
import torch
from torch import nn

from course_lib.models import DynamicsModel, ModelConfig, ReplayBuffer

S, A = 72, 2


def synthetic(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(n, S)).astype(np.float32)
    a = rng.uniform(-1, 1, size=(n, A)).astype(np.float32)
    s1 = s + 0.05 * np.tanh(s @ rng.normal(size=(S, S)) / 8) + 0.1 * a.sum(1, keepdims=True)
    return s, a, s1.astype(np.float32), s[:, 0], (s[:, 1] > 1.5).astype(np.float32)


def bare_loop(n_train: int, epochs: int, batch: int = 128) -> float:
    """Samples/s of a plain loop over pre-made tensors: the floor any wrapper is held to."""
    torch.manual_seed(0)
    net = nn.Sequential(nn.Linear(S + A, 500), nn.ReLU(), nn.Linear(500, 500), nn.ReLU(),
                        nn.Linear(500, 500), nn.ReLU(), nn.Linear(500, S + 2))
    opt = torch.optim.Adam(net.parameters(), lr=1e-4)
    x, y = torch.randn(n_train, S + A), torch.randn(n_train, S + 2)
    start = time.perf_counter()
    for _ in range(epochs):
        perm = torch.randperm(n_train)
        xp, yp = x[perm], y[perm]
        for b in range(0, n_train, batch):
            loss = nn.functional.mse_loss(net(xp[b:b + batch]), yp[b:b + batch])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    return n_train * epochs / (time.perf_counter() - start)


def library_fit(data, epochs: int) -> tuple[float, float]:
    """(samples/s of the training steps, samples/s counting the per-epoch test pass too)."""
    model = DynamicsModel(S, A, ModelConfig(epochs=epochs), device="cpu")
    start = time.perf_counter()
    curve = model.fit(data, progress=False)
    wall = time.perf_counter() - start
    return curve.samples_per_s, curve.n_train * epochs / wall


class Latency(float):
    """Median milliseconds of a call, printed with the best run beside it."""

    best: float = 0.0

    def __format__(self, spec: str) -> str:
        return f"{float(self):{spec}} ms (best {self.best:{spec}})"


def latency_ms(fn, repeats: int = 200) -> Latency:
    for _ in range(10):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    out = Latency(1e3 * statistics.median(times))
    out.best = 1e3 * min(times)
    return out


def predict_latencies(data) -> None:
    for members in (1, 5):
        model = DynamicsModel(S, A, ModelConfig(epochs=1, ensemble_size=members), device="cpu")
        model.fit(tuple(d[:2000] for d in data), progress=False)
        for n in (100, 1000):
            s, a = torch.randn(n, S), torch.rand(n, A) * 2 - 1
            ms = latency_ms(lambda s=s, a=a, model=model: model.predict(s, a))
            with torch.no_grad():
                bare = latency_ms(lambda s=s, a=a, model=model: model.net(torch.cat([s, a], 1)))
            print(f"predict E={members} N={n:5d}: {ms:7.3f}; bare net forward {bare:7.3f}")
        s, plan = torch.randn(100, S), torch.rand(5, 100, A) * 2 - 1

        def decision(s=s, plan=plan, model=model):  # random shooting, K = 100, H = 5
            state = s
            for h in range(5):
                state = model.predict(state, plan[h]).next_states
        print(f"RS decision E={members} K=100 H=5: {latency_ms(decision, 50):7.3f}")


def buffer_memory(n: int = 1_000_000) -> None:
    proc = psutil.Process(os.getpid())
    before = proc.memory_info().rss
    buf = ReplayBuffer(S, A, capacity=n)
    chunk = 1000
    s = np.zeros((chunk, S), np.float32)
    a, r = np.zeros((chunk, A), np.float32), np.zeros(chunk, np.float32)
    t0 = time.perf_counter()
    for _ in range(n // chunk):
        buf.add_episode(s, a, s, r, r)
    fill = time.perf_counter() - t0
    grown = proc.memory_info().rss - before
    print(f"buffer of {n:,} transitions (S={S}, A={A}): arrays {buf.nbytes / 2**20:.0f} MiB, "
          f"RSS grew {grown / 2**20:.0f} MiB, filled in {fill:.1f} s "
          f"({buf.nbytes / n:.0f} bytes per transition)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=20000)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--skip-training", action="store_true")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, "
          f"CPU cores {os.cpu_count()}")
    data = synthetic(args.samples)
    if not args.skip_training:
        training(data, args)
    predict_latencies(data)
    buffer_memory()


def training(data, args) -> None:
    n_train = int(args.samples * 0.8)
    bare, lib, lib_wall = [], [], []
    for _ in range(args.repeats):  # interleaved, best of each, against noise from neighbours
        bare.append(bare_loop(n_train, args.epochs))
        steps, wall = library_fit(data, args.epochs)
        lib.append(steps)
        lib_wall.append(wall)
    b, f, w = max(bare), max(lib), max(lib_wall)
    print(f"training 3x500, batch 128, {n_train} train samples x {args.epochs} epochs:")
    print(f"  bare PyTorch loop      {b:9.0f} samples/s")
    print(f"  DynamicsModel.fit      {f:9.0f} samples/s ({100 * f / b:.0f}% of bare; training steps)")
    print(f"  fit incl. test pass    {w:9.0f} samples/s ({100 * w / b:.0f}% of bare; whole call)")


if __name__ == "__main__":
    main()
