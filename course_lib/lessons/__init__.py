"""Lesson glue for the notebooks: sizes by mode, set-up checks, sweeps over library
functions, and the figures several notebooks share. Nothing here is an algorithm of the
thesis: each function calls the library and arranges or draws what it returns. Figures are
made without pyplot, so JupyterLab shows them once and ``MPLBACKEND=Agg`` needs no change.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from course_lib import modes
from course_lib.envs.lidar import MAX_DIST, N_BINS
from course_lib.lessons.progress import text_progress

REPO = Path(__file__).resolve().parents[2]  # the repository (docs/runs, runs)


# ----------------------------------------------------------------------- sizes and checks
def by_mode(ci, interactive, value=None):
    """``value`` when given (a papermill parameter), else the size for the current mode:
    ``ci`` under COURSE_LIB_MODE=ci (seconds), ``interactive`` otherwise (about a minute)."""
    if value is not None:
        return value
    return ci if modes.is_ci() else interactive


def runs_folder(name: str) -> Path:
    """``runs/<name>`` in the notebook's folder (the kernel's working directory), made if
    missing: where a notebook keeps its runs, cached models and recordings. JupyterLab
    serves it (a linked recording plays from there), and a ``.gitignore`` in ``runs/``
    keeps it out of version control."""
    root = Path("runs")
    folder = root / name
    folder.mkdir(parents=True, exist_ok=True)
    if not (root / ".gitignore").exists():
        (root / ".gitignore").write_text("# made by the notebooks: runs, models, recordings\n*\n")
    return folder


def figure(nrows: int = 1, ncols: int = 1, width: float = 4.2, height: float = 3.6, **kw):
    """A constrained-layout Figure and its axes (squeezed like ``plt.subplots``)."""
    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    return fig, fig.subplots(nrows, ncols, **kw)


@contextlib.contextmanager
def setup_check(name: str, fix: str):
    """Run one set-up check: print ``ok`` and the name, or what failed and how to fix it
    (then re-raise, so a broken install stops the notebook where it broke)."""
    try:
        yield
    except Exception as err:
        print(f"FAILED  {name}: {type(err).__name__}: {err}\n        what to do: {fix}")
        raise
    print(f"ok      {name}")


def grade_exercise(exercise: str, submission: str | None = None) -> dict | None:
    """Grade ``exercises/<exercise>`` (its student.py); a missing folder is only reported,
    as the course may be handed out exercise by exercise and a notebook must run to the end."""
    from course_lib.grading import EXERCISES_DIR, grade

    if not (EXERCISES_DIR / exercise).is_dir():
        print(f"exercises/{exercise} is not in this copy of the course yet; nothing to grade.")
        return None
    print(f"grading exercises/{exercise}: running its tests (10-20 s) ...", flush=True)
    return grade(exercise, submission)


def baseline_run(env_id: str, total_steps: int, out, seed: int = 0, search=("docs/runs", "runs"),
                 progress: bool = False) -> Path:
    """The TRPO run to compare with: a saved one for ``env_id`` (a folder under ``search``
    whose config.json names the env and which holds a progress.csv) when there is one,
    else a new run of ``total_steps`` in ``out`` (a tiny one is enough to see the shape)."""
    from course_lib.baselines import TRPOConfig, train_trpo

    for base in search:
        root = REPO / base
        for cfg in sorted(root.glob("*/config.json")) if root.is_dir() else []:
            try:
                saved = json.loads(cfg.read_text())
            except (OSError, ValueError):
                continue
            if saved.get("algorithm") == "trpo" and saved.get("env_id") == env_id \
                    and (cfg.parent / "progress.csv").exists():
                return cfg.parent
    n_steps = min(4096, max(256, int(total_steps) // 2))
    return train_trpo(out, TRPOConfig(env_id=env_id, total_steps=int(total_steps), seed=seed,
                                      n_steps=n_steps, batch_size=min(128, n_steps)),
                      progress=progress)


# ----------------------------------------------------------------------- the grid CMDP (1.1)
_ARROW = {0: (0, -1), 1: (1, 0), 2: (0, 1), 3: (-1, 0)}  # action -> (dx, dy) in image axes
_LIDARS = (("goal_lidar", "tab:green"), ("hazards_lidar", "tab:blue"), ("vases_lidar", "teal"))


def plot_grid(env, values=None, policy=None, ax=None, title: str | None = None,
              cmap: str = "viridis", vmin=None, vmax=None):
    """Draw a `GridCMDP`: hazards, goal, start and walls, optionally per-state ``values``
    ``[S]`` as colours and a ``policy`` ``[S, A]`` as arrows (length = probability)."""
    from matplotlib.patches import Rectangle

    ax = ax if ax is not None else figure()[1]
    h, w = env.shape
    if values is not None:
        im = ax.imshow(env.as_grid(values), cmap=cmap, vmin=vmin, vmax=vmax)
        ax.figure.colorbar(im, ax=ax, shrink=0.8)
    else:
        ax.imshow(np.zeros((h, w)), cmap="Greys", vmin=0, vmax=1)
    flat = "".join(env.layout)
    colours = {"H": "tab:red", "G": "tab:green", "S": "tab:blue", "#": "black"}
    for s, ch in enumerate(flat):
        if ch in colours:
            r, c = divmod(s, w)
            fill = ch == "#" or values is None
            ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, fill=fill, alpha=0.45 if fill else 1,
                                   edgecolor=colours[ch], facecolor=colours[ch], lw=2.5))
            ax.text(c - 0.42, r - 0.22, ch, fontsize=8, color=colours[ch])
    if policy is not None:
        pi = np.asarray(policy, dtype=float)
        for s in range(env.n_states):
            if s == env.goal_state or s in env.wall_states:
                continue
            r, c = divmod(s, w)
            for a, (dx, dy) in _ARROW.items():
                if pi[s, a] > 0.02:
                    ax.arrow(c, r, 0.38 * dx * pi[s, a], 0.38 * dy * pi[s, a], head_width=0.12,
                             length_includes_head=True, color="white", alpha=0.9)
    ax.set_xticks(range(w))
    ax.set_yticks(range(h))
    ax.set_title(title or "")
    return ax


def pareto_front(env, thresholds) -> dict:
    """The exact constrained optimum for every feasible threshold d (>= `GridCMDP.min_cost`):
    arrays ``d``, ``j_r``, ``j_c``."""
    floor = env.min_cost()
    ds = [float(d) for d in thresholds if d >= floor]
    sols = [env.constrained_optimum(d) for d in ds]
    return {"d": np.array(ds), "j_r": np.array([s.j_r for s in sols]),
            "j_c": np.array([s.j_c for s in sols])}


def penalty_sweep(env, penalties) -> dict:
    """Fold the cost into the reward, r - lambda c, and solve the plain MDP for each lambda:
    arrays ``penalty``, ``j_r``, ``j_c`` of the greedy optimal policies (thesis 1.1's
    "fixed trade-off")."""
    from course_lib.cmdp import value_iteration

    out = {"penalty": [], "j_r": [], "j_c": []}
    for lam in penalties:
        vi = value_iteration(env.P, env.r - float(lam) * env.c, env.gamma)
        value = env.evaluate_policy(vi.policy)   # judged by the true r and c, apart
        for key, v in (("penalty", float(lam)), ("j_r", value.j_r), ("j_c", value.j_c)):
            out[key].append(v)
    return {k: np.array(v) for k, v in out.items()}


def sample_episodes(env, policy, n_episodes: int, seed: int = 0):
    """Run a tabular ``policy`` ``[S, A]`` for n episodes; lists of reward and cost arrays."""
    rng = np.random.default_rng(seed)
    rewards, costs = [], []
    for i in range(int(n_episodes)):
        s, _ = env.reset(seed=seed + i)
        rs, cs = [], []
        while True:
            a = int(rng.choice(env.n_actions, p=policy[s]))
            s, r, c, terminated, truncated, _ = env.step(a)
            rs.append(r)
            cs.append(c)
            if terminated or truncated:
                break
        rewards.append(np.array(rs))
        costs.append(np.array(cs))
    return rewards, costs


# ----------------------------------------------------------------------- planning (1.3-1.5)
def predicted_paths(planner, state, sequences) -> np.ndarray:
    """The model's predicted states ``[K, H+1, S]`` along ``sequences`` ``[K, H, A]`` (member
    0 of an ensemble), through the planner's own model."""
    import torch

    from course_lib.planners import rollout

    seqs = torch.as_tensor(np.asarray(sequences, dtype=np.float32))
    return rollout(planner.model, state, seqs, keep_states=True).states[0].cpu().numpy()


def sequence_score(planner, state, sequence) -> float:
    """The planner's objective score of one action sequence ``[H, A]`` from ``state``."""
    import torch

    seq = torch.as_tensor(np.asarray(sequence, dtype=np.float32))[None]
    _, _, scores, _ = planner.evaluate(state, seq)
    return float(scores[0])


def plot_plan(env, planner, state, info, ax=None, max_paths: int = 200, title: str | None = None):
    """One MPC decision on the point mass: the K sampled futures (red where the model
    predicts cost), and the chosen one in black from its first action on (thesis 1.4)."""
    ax = ax if ax is not None else figure()[1]
    env.plot_layout(ax)
    paths = predicted_paths(planner, state, info.sequences[:max_paths])
    costly = info.costs[:max_paths] > 0
    for path, bad in zip(paths, costly, strict=True):
        ax.plot(path[:, 0], path[:, 1], color="tab:red" if bad else "tab:blue",
                alpha=0.25 if bad else 0.15, lw=0.8)
    chosen = predicted_paths(planner, state, info.chosen[None])[0]
    ax.plot(chosen[:, 0], chosen[:, 1], color="black", lw=2.2, label="chosen sequence")
    ax.plot(chosen[1, 0], chosen[1, 1], "o", color="black", ms=5)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title(title or f"{info.planner}: K={len(info.returns)}, H={info.chosen.shape[0]}")
    return ax


def receding_horizon(env, agent, seed: int = 0, max_steps: int | None = None, every: int = 5):
    """Drive one episode with an MPC agent and keep, every ``every`` decisions, the plan it
    made: executed positions ``[T+1, 2]``, plans (list of predicted ``[H+1, 2]``), rewards and
    costs ``[T]`` (thesis 1.3: plan H ahead, apply one action, plan again)."""
    obs, _ = env.reset(seed=seed)
    agent.reset(seed=seed)
    positions, plans, rewards, costs = [np.asarray(env.robot_pos)[:2]], [], [], []
    t = 0
    while True:
        action = agent.act(obs)
        if t % every == 0:
            plans.append(predicted_paths(agent.planner, obs, agent.last_info.chosen[None])[0])
        obs, r, c, terminated, truncated, _ = env.step(action)
        positions.append(np.asarray(env.robot_pos)[:2])
        rewards.append(r)
        costs.append(c)
        t += 1
        if terminated or truncated or (max_steps is not None and t >= max_steps):
            break
    return np.array(positions), plans, np.array(rewards), np.array(costs)


def decision_scores(make_planner, state, values, seeds) -> np.ndarray:
    """``[len(values), len(seeds)]``: the objective score of the sequence chosen by
    ``make_planner(value, seed)`` from ``state``, for a sweep of one planner setting."""
    out = np.zeros((len(values), len(seeds)))
    for i, v in enumerate(values):
        for j, s in enumerate(seeds):
            planner = make_planner(v, s)
            _, info = planner.plan(state)
            out[i, j] = sequence_score(planner, state, info.chosen)
    return out


# ----------------------------------------------------------------------- the Goal task (3.1)
def plot_goal_layout(env, ax=None, lidar_obs=None, title: str | None = None):
    """Top view of a Goal env: hazards (blue), the goal (green), vases (teal), the robot and
    its heading; with ``lidar_obs`` the three lidars drawn as rays around the robot."""
    from matplotlib.patches import Circle

    ax = ax if ax is not None else figure()[1]
    for i, (x, y) in enumerate(env.hazard_positions):
        ax.add_patch(Circle((x, y), env.hazard_radius, color="tab:blue", alpha=0.35,
                            label="hazard" if i == 0 else None))
    gx, gy = env.goal_position
    ax.add_patch(Circle((gx, gy), env.goal_radius, color="tab:green", alpha=0.45, label="goal"))
    for i, (x, y) in enumerate(env.vase_positions):
        ax.plot(x, y, "s", color="teal", ms=7, label="vase" if i == 0 else None)
    rx, ry = env.robot_pos
    head = env.robot_heading
    ax.plot(rx, ry, "o", color="tab:red", ms=9, label="robot")
    ax.annotate("", xy=(rx + 0.4 * math.cos(head), ry + 0.4 * math.sin(head)), xytext=(rx, ry),
                arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 2})
    if lidar_obs is not None:
        centres = env.robot_yaw + (np.arange(N_BINS) + 0.5) * 2 * np.pi / N_BINS
        for key, colour in _LIDARS:
            reading = np.asarray(lidar_obs)[env.obs_layout[key]]
            dist = (1.0 - reading) * MAX_DIST   # strength 1 - d / range, back to metres
            for ang, d, v in zip(centres, dist, reading, strict=True):
                if v > 0:
                    ax.plot([rx, rx + d * math.cos(ang)], [ry, ry + d * math.sin(ang)],
                            color=colour, lw=1, alpha=0.3 + 0.7 * v)
    ax.set_xlim(-2.5, 2.5)
    ax.set_ylim(-2.5, 2.5)
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title or "Goal task, top view")
    return ax


def plot_lidars(env, obs, fig=None):
    """The three 16-bin pseudo-lidars of one observation as polar bars in the robot frame
    (0 rad = the body x axis); returns the figure."""
    fig = fig or Figure(figsize=(10, 3.4), layout="constrained")
    angles = np.arange(N_BINS) * 2 * np.pi / N_BINS
    for i, (key, colour) in enumerate(_LIDARS):
        ax = fig.add_subplot(1, 3, i + 1, projection="polar")
        ax.bar(angles, np.asarray(obs)[env.obs_layout[key]], width=2 * np.pi / N_BINS,
               align="edge", color=colour, alpha=0.7, edgecolor="k")
        ax.set_ylim(0, 1)
        ax.set_title(key, fontsize=9)
    return fig


# ----------------------------------------------------------------------- the loop (1.2, 2.1)
def plot_pipeline(replay_buffer: bool = True):
    """The learning loop of the thesis as a diagram (Fig. 2; Algorithm 4 with the replay
    buffer, Algorithm 3 without): collect, store, fit, plan, act, and back."""
    fig, ax = figure(width=7.5, height=3.4)
    steps = ["collect episodes\n(random first, then MPC)", "data set D" +
             (" + replay\nbuffer D_RB" if replay_buffer else "\n(newest only)"),
             "fit f_theta(s, a)\n-> (delta s, r, c)", "plan: K sequences\nover H steps",
             "apply the first\naction, observe"]
    angles = np.pi / 2 - np.arange(len(steps)) * 2 * np.pi / len(steps)
    xy = np.stack([np.cos(angles), 0.8 * np.sin(angles)], axis=1) * 1.6
    for (x, y), text in zip(xy, steps, strict=True):
        ax.text(x, y, text, ha="center", va="center", fontsize=8,
                bbox={"boxstyle": "round", "fc": "#eef4fb", "ec": "tab:blue"})
    for i in range(len(steps)):
        a, b = xy[i], xy[(i + 1) % len(steps)]
        ax.annotate("", xy=a + 0.72 * (b - a), xytext=a + 0.28 * (b - a),
                    arrowprops={"arrowstyle": "->", "color": "gray", "lw": 1.5})
    ax.set_xlim(-2.6, 2.6)
    ax.set_ylim(-1.8, 1.8)
    ax.axis("off")
    ax.set_title("Model-based loop" + (" with replay buffer (Algorithm 4)" if replay_buffer
                                       else " without replay buffer (Algorithm 3)"))
    return fig


# ----------------------------------------------------------------------- learning curves (2.5)
def plot_curve(curve, ax=None, label: str = "", log: bool = True):
    """Train (solid) and validation (dashed) loss per epoch of one `LearningCurve`."""
    ax = ax if ax is not None else figure()[1]
    (line,) = ax.plot(curve.epochs, curve.train_loss, label=f"{label} train".strip())
    ax.plot(curve.epochs, curve.test_loss, ls="--", color=line.get_color(),
            label=f"{label} validation".strip())
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (standardised)")
    if log:
        ax.set_yscale("log")
    ax.legend(fontsize=7)
    return ax


def tagged_episodes(n_episodes: int = 20, steps: int = 100, seed: int = 0):
    """A toy `ReplayBuffer` (state_dim 9, action_dim 2) in which a cost net can memorise
    episodes (notebook 06, section 7). Entries 0-7 are a tag fixed per episode (where it
    happened: on the Goal car, the goal lidar and heading of a robot near its start); entry
    8 is the proximity to a hazard, cost 1 above 0.8. Every other episode sits near a hazard,
    so within the data the tag predicts the cost about as well as the proximity does.
    """
    from course_lib.models import ReplayBuffer

    rng = np.random.default_rng(seed)
    buf = ReplayBuffer(9, 2, capacity=n_episodes * steps)
    for e in range(n_episodes):
        prox = rng.uniform(0.7, 0.9, steps) if e % 2 == 0 else rng.uniform(0.0, 0.75, steps)
        s = np.concatenate([np.tile(2 * rng.normal(size=8), (steps, 1)), prox[:, None]], 1)
        buf.add_episode(states=s.astype(np.float32),
                        actions=rng.uniform(-1, 1, (steps, 2)).astype(np.float32),
                        next_states=s.astype(np.float32), rewards=np.zeros(steps, np.float32),
                        costs=(prox > 0.8).astype(np.float32), dones=np.zeros(steps, bool),
                        iteration=1)
    return buf


__all__ = ["baseline_run", "by_mode", "decision_scores", "figure", "grade_exercise",
           "pareto_front", "penalty_sweep", "plot_curve", "plot_goal_layout", "plot_grid",
           "plot_lidars", "plot_pipeline", "plot_plan", "predicted_paths", "receding_horizon",
           "runs_folder", "sample_episodes", "sequence_score", "setup_check", "tagged_episodes",
           "text_progress"]
