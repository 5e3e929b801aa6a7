"""The learning loop's figures, each from a run folder by one call (thesis 3.5, Fig. 23-28).

* `plot_learning_curves`: train and validation loss of every fit, one after the other,
  with the iteration boundaries marked (Fig. 23 without the replay buffer, Fig. 26 with).
* `plot_return_cost`: episodic return J_r and cost J_c over the episodes, with the
  evaluation means per iteration and, optionally, a model-free value dashed (Fig. 27-28).
* `plot_compare`: several runs' return and cost against env steps in one figure (the MPC
  runs and the TRPO baseline write the same progress.csv columns).
* `plot_cem_iterations`: one CEM decision's Gaussian narrowing over its iterations (1.5).
* `lr_sweep`, `plot_lr_sweep`: one net fitted at several learning rates (Fig. 24-25).

Figures are built with `matplotlib.figure.Figure` (no pyplot state), so they can be saved
from a script and shown in a notebook alike.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from course_lib.mpc.runfolder import RunFolder, read_progress


def plot_learning_curves(run, title: str | None = None) -> Figure:
    """Train and validation loss per epoch of every fit in a run (Fig. 23 / 26)."""
    curves = RunFolder(run).curves()
    fig = Figure(figsize=(7, 3.5), layout="constrained")
    ax = fig.add_subplot()
    offset = 0
    for k, (it, curve) in enumerate(sorted(curves.items())):
        n = len(curve["train_loss"])
        x = offset + np.arange(1, n + 1)
        ax.plot(x, curve["train_loss"], color="tab:blue", label="train loss" if k == 0 else None)
        ax.plot(x, curve["test_loss"], color="tab:orange",
                label="validation loss" if k == 0 else None)
        if k:
            ax.axvline(offset + 0.5, color="gray", lw=0.8, ls=":")
        ax.text(offset + 1, 1.0, f"iter {it}", transform=ax.get_xaxis_transform(),
                va="top", fontsize=8, color="gray")
        offset += n
    ax.set_xlabel("epoch (fits of all iterations, one after another)")
    ax.set_ylabel("loss (standardised)")
    ax.set_yscale("log")
    ax.set_title(title or "Model fits: training and validation loss")
    if curves:
        ax.legend()
    return fig


def plot_return_cost(run, return_reference: float | None = None,
                     cost_reference: float | None = None, title: str | None = None) -> Figure:
    """Episodic return and cost over the run's episodes (Fig. 27-28); dashed references."""
    rows = read_progress(run)
    fig = Figure(figsize=(7, 5.5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for ax, key, label, ref in ((axes[0], "ep_return", "episodic return J_r", return_reference),
                                (axes[1], "ep_cost", "episodic cost J_c", cost_reference)):
        for phase, style in (("random", "tab:gray"), ("mpc", "tab:blue")):
            sel = [r for r in rows if r.get("phase") == phase]
            if sel:
                ax.plot([r["episode"] for r in sel], [r[key] for r in sel], ".", ms=4,
                        color=style, label=f"{phase} episodes")
        evals = _eval_means(rows, key)
        if evals:
            x, mean, std = (np.asarray(v) for v in zip(*evals, strict=True))
            ax.errorbar(x, mean, yerr=std, color="tab:green", marker="o", capsize=3,
                        label="evaluation mean (per iteration)")
        if ref is not None:
            ax.axhline(ref, color="black", ls="--", lw=1, label="model-free at convergence")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    axes[1].set_xlabel("episode")
    axes[0].set_title(title or "Return and cost over episodes")
    return fig


def _eval_means(rows: list[dict], key: str, x: str = "episode"):
    """(x, mean, std) of the evaluation rows of each iteration."""
    out = []
    for it in sorted({r["iteration"] for r in rows if r.get("phase") == "eval"}):
        sel = [r for r in rows if r.get("phase") == "eval" and r["iteration"] == it]
        values = np.asarray([r[key] for r in sel], dtype=float)
        out.append((max(r[x] for r in sel), values.mean(), values.std()))
    return out


def plot_compare(runs, labels=None, title: str | None = None) -> Figure:
    """Return and cost against env steps for several runs in one figure.

    A run with evaluation rows (an MPC run) is drawn as the evaluation mean +- std per
    iteration; a run without (the TRPO baseline) as its episodes, with a running mean.
    """
    runs = [Path(r) for r in runs]
    labels = list(labels) if labels is not None else [r.name for r in runs]
    if len(labels) != len(runs):
        raise ValueError(f"labels: got {len(labels)}, expected one per run ({len(runs)})")
    fig = Figure(figsize=(7, 5.5), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for run, label in zip(runs, labels, strict=True):
        rows = read_progress(run)
        for ax, key in ((axes[0], "ep_return"), (axes[1], "ep_cost")):
            evals = _eval_means(rows, key, x="env_steps")
            if evals:
                x, mean, std = (np.asarray(v) for v in zip(*evals, strict=True))
                ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=label)
            elif rows:
                x = np.asarray([r["env_steps"] for r in rows], dtype=float)
                y = np.asarray([r[key] for r in rows], dtype=float)
                w = max(1, len(y) // 20)
                smooth = np.convolve(y, np.ones(w) / w, mode="valid")
                ax.plot(x[w - 1:], smooth, label=label)
    axes[0].set_ylabel("episodic return J_r")
    axes[1].set_ylabel("episodic cost J_c")
    axes[1].set_xlabel("env steps")
    axes[0].set_title(title or "Return and cost against env steps")
    for ax in axes:
        ax.legend(fontsize=8)
    return fig


def plot_cem_iterations(info, dim: int = 0) -> Figure:
    """One CEM decision: mean +- std of action entry ``dim`` over the horizon, per iteration,
    and the elites' score climbing (thesis 1.5)."""
    steps = info.iterations
    if not steps:
        raise ValueError("info: has no CEM iterations (was it made by a CEM planner?)")
    fig = Figure(figsize=(8, 3.2), layout="constrained")
    left, right = fig.subplots(1, 2)
    h = np.arange(steps[0].mean.shape[0])
    colors = [(0.1, 0.3, 0.9, 0.25 + 0.75 * i / max(len(steps) - 1, 1)) for i in range(len(steps))]
    for i, (step, color) in enumerate(zip(steps, colors, strict=True)):
        mu, sd = step.mean[:, dim], step.std[:, dim]
        left.plot(h, mu, color=color, label=f"iteration {i + 1}")
        left.fill_between(h, mu - sd, mu + sd, color=color, alpha=0.15)
    left.set_xlabel("step j of the horizon")
    left.set_ylabel(f"action[{dim}]: mean +- std")
    left.legend(fontsize=7)
    right.plot(np.arange(1, len(steps) + 1), [s.elite_score for s in steps], "o-",
               label="elites (mean)")
    right.plot(np.arange(1, len(steps) + 1), [s.best_score for s in steps], "s--", label="best")
    right.set_xlabel("CEM iteration")
    right.set_ylabel("objective score")
    right.legend(fontsize=7)
    return fig


def save_run_figures(run) -> list[Path]:
    """Draw the loop's figures into ``RUN/figures`` and return their paths."""
    folder = RunFolder(run)
    folder.figures.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, make in (("learning_curves.png", plot_learning_curves),
                       ("return_cost.png", plot_return_cost)):
        path = folder.figures / name
        tmp = path.with_name(f".{name}.tmp.png")
        make(run).savefig(tmp, dpi=110)
        tmp.replace(path)
        paths.append(path)
    return paths


def lr_sweep(data, lrs, state_dim: int, action_dim: int, *, epochs: int = 30,
             hidden_sizes=(200, 200, 200), seed: int = 0, progress: bool = False) -> dict:
    """The learning curve (`LearningCurve.to_dict`) of the same network fitted on the same
    ``data`` at each learning rate in ``lrs``, by lr (for Fig. 24-25)."""
    from course_lib.models import DynamicsModel, ModelConfig

    return {float(lr): DynamicsModel(state_dim, action_dim, ModelConfig(
        hidden_sizes=tuple(hidden_sizes), lr=float(lr), epochs=epochs, seed=seed)).fit(
            data, progress=progress).to_dict() for lr in lrs}


def plot_lr_sweep(curves: dict, title: str | None = None) -> Figure:
    """Fig. 24-25: train and test loss per epoch for each learning rate, side by side."""
    fig = Figure(figsize=(3.2 * len(curves), 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(curves), sharey=True))
    for ax, (lr, curve) in zip(axes, sorted(curves.items(), reverse=True), strict=True):
        epochs = np.arange(1, len(curve["train_loss"]) + 1)
        ax.plot(epochs, curve["train_loss"], label="train")
        ax.plot(epochs, curve["test_loss"], label="test")
        ax.set(title=f"lr = {lr:g}", xlabel="epoch", yscale="log")
    axes[0].set_ylabel("loss (standardised)")
    axes[0].legend()
    fig.suptitle(title or "Learning rate: over- and underfitting")
    return fig
