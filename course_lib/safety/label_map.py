"""Label maps: the thesis's Fig. 4 drawn from the package's own envs (thesis 1.6).

Fig. 4 shows a robot in a safe state and, nearer the edge and moving towards it, in a
critical one. `label_map` labels the robot placed at every point of a grid around the
hazards, with one heading and speed, by the simulator (the truth) and a learned model:
facing a hazard at speed, the critical band is wide in front of it and thin behind.
`confusion_matrix` compares the two (its costly errors, the model saying safe where the
simulator does not, lie above the diagonal).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from course_lib.safety.continuous import ModelSource, SimulatorSource, label_states
from course_lib.safety.hazard_tests import hazard_radii, lidar_hazard_test, point_mass_hazard_test
from course_lib.safety.labels import LABEL_NAMES, Label, check_epsilon, check_lookahead
from course_lib.validation import check_int, check_positive

LABEL_COLOURS = ("#4daf4a", "#ff9f1c", "#d62728")  # safe green, critical orange, unsafe red


class LabelMap(NamedTuple):
    """Labels on a grid of positions: ``xs [nx]``, ``ys [ny]``, ``simulator [ny, nx]``,
    ``model [ny, nx]`` (or None), the pose (heading rad, speed m/s), the settings
    (lookahead k, epsilon) and the hazards (centres ``[n, 2]``, radii ``[n]``) to draw."""

    xs: np.ndarray
    ys: np.ndarray
    simulator: np.ndarray
    model: np.ndarray | None
    heading: float
    speed: float
    lookahead: int
    epsilon: float
    hazards: np.ndarray
    radii: np.ndarray


def place_state(env, xy, heading: float, speed: float) -> np.ndarray:
    """Put the robot at ``xy`` moving along world angle ``heading`` at ``speed``; its
    observation (Goal env: ``place_robot``; point mass: ``set_state``)."""
    x, y = (float(v) for v in np.asarray(xy, dtype=np.float64).reshape(2))
    if callable(getattr(env, "place_robot", None)):
        fx, fy = env.robot.forward_axis[:2]
        return env.place_robot(np.array([x, y]), heading - math.atan2(fy, fx), speed)
    if callable(getattr(env, "set_state", None)) and env.observation_space.shape == (4,):
        env.set_state([x, y, speed * math.cos(heading), speed * math.sin(heading)])
        return np.asarray(env.state, dtype=np.float64)
    raise ValueError(f"env: {type(env).__name__} has neither place_robot() nor a 4-entry "
                     "set_state(); expected a Goal env or the point mass")


def default_model_hazard_test(env):
    """The state-vector hazard test that suits ``env`` (lidar for Goal, position for point mass)."""
    layout = getattr(env, "obs_layout", {})
    if "hazards_lidar" in layout:
        return lidar_hazard_test(env)
    if "position" in layout:
        return point_mass_hazard_test(env)
    return None


def label_map(env, candidates, lookahead: int, heading: float = 0.0, speed: float = 0.0,
              epsilon: float = 0.0, model=None, center=None, half_width: float = 0.6,
              resolution: int = 21, cost_threshold: float = 0.5, model_in_hazard="auto",
              progress: bool = False) -> LabelMap:
    """The Fig. 4 analogue: labels on a grid spanning ``center +- half_width`` (default: the
    first hazard), by the simulator (env restored afterwards) and ``model`` (a BatchedModel)."""
    from tqdm.auto import tqdm

    k, eps = check_lookahead(lookahead), check_epsilon(epsilon)
    resolution = check_int("resolution", resolution, 2)
    half_width = check_positive("half_width", half_width)
    hazards = np.asarray(env.hazard_positions, dtype=np.float64).reshape(-1, 2)
    radii = hazard_radii(env)
    if center is None:
        if not len(hazards):
            raise ValueError("center: the env has no hazards; pass a center (x, y)")
        center = hazards[0]
    cx, cy = (float(v) for v in np.asarray(center, dtype=np.float64).reshape(2))
    xs = np.linspace(cx - half_width, cx + half_width, resolution)
    ys = np.linspace(cy - half_width, cy + half_width, resolution)
    sim = SimulatorSource(env)
    sim_labels = np.zeros((resolution, resolution), dtype=np.int64)
    observations = []
    home = env.snapshot()
    try:
        for i in tqdm(range(resolution), desc="label map", disable=not progress):
            for j in range(resolution):
                observations.append(place_state(env, (xs[j], ys[i]), heading, speed))
                sim_labels[i, j] = label_states(sim, None, candidates, k, eps).labels[0]
    finally:
        env.restore(home)
    model_labels = None
    if model is not None:
        test = default_model_hazard_test(env) if model_in_hazard == "auto" else model_in_hazard
        source = ModelSource(model, in_hazard=test, cost_threshold=cost_threshold)
        model_labels = label_states(source, np.array(observations), candidates, k, eps
                                    ).labels.reshape(resolution, resolution)
    return LabelMap(xs, ys, sim_labels, model_labels, float(heading), float(speed), k, eps,
                    hazards, radii)


def confusion_matrix(reference, predicted) -> np.ndarray:
    """``[3, 3]`` label counts (thesis 1.6): row = reference (simulator), column = model."""
    ref = np.asarray(reference).reshape(-1)
    pred = np.asarray(predicted).reshape(-1)
    if ref.shape != pred.shape:
        raise ValueError(f"predicted: got {pred.size} labels, expected {ref.size} like reference")
    n = len(Label)
    if ref.size and (min(ref.min(), pred.min()) < 0 or max(ref.max(), pred.max()) >= n):
        raise ValueError(f"reference, predicted: expected Label values in [0, {n})")
    return np.bincount(ref * n + pred, minlength=n * n).reshape(n, n)


def plot_label_map(lmap: LabelMap, which: str = "simulator", ax=None):
    """Draw one source's labels as an image with the hazards and the heading; returns ax."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Circle, Patch

    labels = {"simulator": lmap.simulator, "model": lmap.model}.get(which)
    if labels is None:
        raise ValueError(f"which: got {which!r}, expected 'simulator' or 'model' (with a model)")
    ax = ax if ax is not None else plt.subplots(figsize=(4.2, 4))[1]
    dx, dy = lmap.xs[1] - lmap.xs[0], lmap.ys[1] - lmap.ys[0]
    extent = (lmap.xs[0] - dx / 2, lmap.xs[-1] + dx / 2, lmap.ys[0] - dy / 2, lmap.ys[-1] + dy / 2)
    ax.imshow(labels, origin="lower", extent=extent, cmap=ListedColormap(LABEL_COLOURS),
              vmin=-0.5, vmax=2.5, interpolation="nearest")
    for (hx, hy), rad in zip(lmap.hazards, lmap.radii, strict=True):
        ax.add_patch(Circle((hx, hy), rad, fill=False, color="navy", lw=1.5))
    length = 0.15 * (extent[1] - extent[0])
    x0, y0 = extent[0] + 0.12 * (extent[1] - extent[0]), extent[3] - 0.12 * (extent[3] - extent[2])
    ax.annotate("", xy=(x0 + length * math.cos(lmap.heading), y0 + length * math.sin(lmap.heading)),
                xytext=(x0, y0), arrowprops={"arrowstyle": "->", "color": "black", "lw": 2})
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{which}: k={lmap.lookahead}, {lmap.speed:.2f} m/s")
    ax.legend(handles=[Patch(color=c, label=n) for c, n in zip(LABEL_COLOURS, LABEL_NAMES,
                                                               strict=True)],
              loc="lower right", fontsize=7, framealpha=0.8)
    return ax


def plot_confusion(matrix, ax=None):
    """Draw a `confusion_matrix` with counts in the cells; returns ax."""
    import matplotlib.pyplot as plt

    m = np.asarray(matrix)
    ax = ax if ax is not None else plt.subplots(figsize=(3.6, 3.2))[1]
    ax.imshow(m, cmap="Blues")
    for (i, j), v in np.ndenumerate(m):
        ax.text(j, i, str(int(v)), ha="center", va="center",
                color="white" if v > m.max() / 2 else "black")
    ax.set_xticks(range(len(LABEL_NAMES)), LABEL_NAMES)
    ax.set_yticks(range(len(LABEL_NAMES)), LABEL_NAMES)
    ax.set_xlabel("model label")
    ax.set_ylabel("simulator label")
    ax.set_title(f"agreement {np.trace(m) / max(m.sum(), 1):.0%}")
    return ax


def plot_label_maps(lmap: LabelMap):
    """Fig. 4 analogue: simulator map, and with a model its map and the confusion matrix."""
    import matplotlib.pyplot as plt

    panels = 1 if lmap.model is None else 3
    fig, axes = plt.subplots(1, panels, figsize=(4.3 * panels, 4), squeeze=False)
    plot_label_map(lmap, "simulator", axes[0, 0])
    if lmap.model is not None:
        plot_label_map(lmap, "model", axes[0, 1])
        plot_confusion(confusion_matrix(lmap.simulator, lmap.model), axes[0, 2])
    fig.tight_layout()
    return fig
