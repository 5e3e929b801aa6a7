"""The thesis's chapter 3 results from the package's own runs (thesis 3.5).

Each figure is one call on saved run folders (config.json, progress.csv, curves/), so
docs/results.md can be rebuilt from docs/runs/ without rerunning anything:

* Fig. 21-22: `fig_trpo` (TRPO return and cost against env steps);
* Fig. 23 / 26: `course_lib.mpc.plots.plot_learning_curves` on a run without / with the
  replay buffer;
* Fig. 24-25: `fig_lr_sweep` (train and test loss for several learning rates: too high a
  rate is noisy or diverges, too low a rate underfits in the same number of epochs);
* Fig. 27-28: `fig_mpc_vs_trpo` (MPC return and cost over episodes, TRPO at convergence
  dashed).

`results_table` summarises the final evaluation of several seeds per method.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from course_lib.mpc.plots import plot_compare, plot_return_cost
from course_lib.mpc.runfolder import read_progress

PHASE_RANDOM, PHASE_EVAL = "random", "eval"


def final_episodes(run) -> tuple[int, list[dict]]:
    """The last evaluated iteration of a run and its evaluation episodes: the loop's own,
    plus those of ``evaluation.json`` (the ``evaluate`` command: the final model again,
    on new seeds) when it is of the same iteration."""
    evals = [r for r in read_progress(run) if r.get("phase") == PHASE_EVAL]
    if not evals:
        raise ValueError(f"run: {run} has no evaluation episodes")
    last = max(r["iteration"] for r in evals)
    sel = [r for r in evals if r["iteration"] == last]
    extra = Path(run) / "evaluation.json"
    if extra.exists():
        again = load_json(extra)
        if again.get("iteration") == last:
            sel = sel + list(again["episodes"])
    return last, sel


def final_eval(run) -> dict:
    """Mean return, cost and goals of a run's final evaluation episodes (`final_episodes`),
    and the env steps it collected to get there (evaluation episodes not counted)."""
    rows = read_progress(run)
    last, sel = final_episodes(run)
    steps = max(r["env_steps"] for r in rows if r.get("phase") != PHASE_EVAL)
    return {"iteration": last, "episodes": len(sel), "env_steps": int(steps),
            "ep_return": float(np.mean([r["ep_return"] for r in sel])),
            "ep_cost": float(np.mean([r["ep_cost"] for r in sel])),
            "goals": float(np.mean([r["goals"] for r in sel]))}


def random_episodes(run) -> list[dict]:
    """The random-action episodes of a run's first iteration (the random baseline)."""
    return [r for r in read_progress(run) if r.get("phase") == PHASE_RANDOM]


def trpo_window(run, first_step: int | None = None, last_fraction: float = 0.1) -> dict:
    """TRPO's mean return / cost / goals over its last episodes (its value "at convergence"),
    and the env steps of the first episode whose running mean reaches ``first_step``."""
    rows = read_progress(run)
    if not rows:
        raise ValueError(f"run: {run} has no episodes")
    n = max(1, int(len(rows) * last_fraction))
    tail = rows[-n:]
    return {"env_steps": int(rows[-1]["env_steps"]), "episodes": n,
            "ep_return": float(np.mean([r["ep_return"] for r in tail])),
            "ep_cost": float(np.mean([r["ep_cost"] for r in tail])),
            "goals": float(np.mean([r["goals"] for r in tail]))}


def steps_to_reach(run, column: str, target: float, window: int = 20) -> int | None:
    """Env steps after which the running mean (over ``window`` episodes) of ``column``
    first reaches ``target``; None if it never does. Used for the sample-efficiency ratio."""
    rows = [r for r in read_progress(run) if r.get("phase") != PHASE_RANDOM]
    values = np.asarray([r[column] for r in rows], dtype=float)
    if len(values) < window:
        window = max(1, len(values))
    means = np.convolve(values, np.ones(window) / window, mode="valid")
    hit = np.nonzero(means >= target)[0]
    return int(rows[hit[0] + window - 1]["env_steps"]) if hit.size else None


def results_table(methods: Mapping[str, Sequence], random_runs: Sequence = ()) -> str:
    """A markdown table: per method, mean +- std over its seeds of the final evaluation's
    return, cost and goals per episode, with the env steps used and the number of seeds."""
    lines = ["| method | seeds | env steps | return | cost | goals |",
             "|---|---|---|---|---|---|"]
    rnd = [r for run in random_runs for r in random_episodes(run)]
    if rnd:
        lines.append(_row("random actions", [{"ep_return": r["ep_return"], "ep_cost": r["ep_cost"],
                                              "goals": r["goals"]} for r in rnd],
                          f"{len(rnd)} episodes", "0"))
    for name, runs in methods.items():
        finals = [final_eval(r) for r in runs]
        if finals:
            steps = sorted({f["env_steps"] for f in finals})
            lines.append(_row(name, finals, str(len(finals)),
                              "/".join(f"{s:,}" for s in steps)))
    return "\n".join(lines)


def _row(name, items, seeds, steps) -> str:
    def ms(key):
        v = np.asarray([i[key] for i in items], dtype=float)
        return f"{v.mean():.2f} ± {v.std():.2f}"
    return f"| {name} | {seeds} | {steps} | {ms('ep_return')} | {ms('ep_cost')} | {ms('goals')} |"


def fig_trpo(run) -> Figure:
    """Fig. 21-22: TRPO's episodic return and cost against env steps (running mean)."""
    return plot_compare([run], ["TRPO (unconstrained)"], title="TRPO on SafeCarGoal1")


def fig_mpc_vs_trpo(mpc_run, trpo_run=None, title: str | None = None) -> Figure:
    """Fig. 27-28: MPC return and cost over episodes, TRPO's value at convergence dashed."""
    ref = trpo_window(trpo_run) if trpo_run is not None else None
    return plot_return_cost(mpc_run, return_reference=ref and ref["ep_return"],
                            cost_reference=ref and ref["ep_cost"], title=title)


def lr_sweep(data, lrs: Sequence[float], state_dim: int, action_dim: int, *, epochs: int = 30,
             hidden_sizes=(200, 200, 200), seed: int = 0, progress: bool = False) -> dict:
    """Fit the same network on the same data at each learning rate; the learning curves by
    lr (for Fig. 24-25). ``data`` is anything `DynamicsModel.fit` accepts."""
    from course_lib.models import DynamicsModel, ModelConfig

    curves = {}
    for lr in lrs:
        model = DynamicsModel(state_dim, action_dim,
                              ModelConfig(hidden_sizes=tuple(hidden_sizes), lr=float(lr),
                                          epochs=epochs, seed=seed))
        curves[float(lr)] = model.fit(data, progress=progress).to_dict()
    return curves


def fig_lr_sweep(curves: Mapping[float, dict], title: str | None = None) -> Figure:
    """Fig. 24-25: train and test loss per epoch for each learning rate, side by side."""
    fig = Figure(figsize=(3.2 * len(curves), 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(curves), sharey=True))
    for ax, (lr, curve) in zip(axes, sorted(curves.items(), reverse=True), strict=True):
        epochs = np.arange(1, len(curve["train_loss"]) + 1)
        ax.plot(epochs, curve["train_loss"], label="train")
        ax.plot(epochs, curve["test_loss"], label="test")
        ax.set_title(f"lr = {lr:g}")
        ax.set_xlabel("epoch")
        ax.set_yscale("log")
    axes[0].set_ylabel("loss (standardised)")
    axes[0].legend()
    fig.suptitle(title or "Learning rate: over- and underfitting")
    return fig


def save_figure(fig: Figure, path) -> Path:
    """Save atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=100)
    tmp.replace(path)
    return path


def load_json(path) -> dict:
    return json.loads(Path(path).read_text())
