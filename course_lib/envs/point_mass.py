"""A 2-D point mass among circular hazards, the stage of the first planning lessons (thesis
1.1, 1.3): a puck must reach a goal disc past a hazard disc on the straight line from the
start. Plain numpy, fast for thousands of rollouts; exact as a torch model (`true_model`).

The rules, exactly (state s = (x, y, vx, vy), action a = (ax, ay) clipped to [-1, 1]^2):

- ``v' = v + dt * (max_accel * a - damping * v) + noise_std * eps``, eps ~ N(0, I_2)
  (``noise_std = 0`` by default), each component clipped to ``[-max_speed, max_speed]``
  (inactive without noise at the defaults: top speed max_accel / damping = 1 < 2); then
  ``p' = p + dt * v'`` (semi-implicit Euler). Walls: p' is clipped to ``[-L, L]^2``
  (L = ``arena_half_width``) and the velocity component that hit a wall is set to 0.
- Reward = ``dist(p, goal) - dist(p', goal)`` (as in Safety Gym), plus ``goal_bonus`` when
  p' is in the goal disc; cost = 1 when p' is in any hazard disc (``dist <= radius``).
- Reaching the goal ends the episode when ``terminate_on_goal`` (default; otherwise the
  bonus is paid on every step in the goal); truncation after ``max_episode_steps``.
- The start is uniform in a square of half-width ``start_spread`` around ``start``, at rest,
  drawn with the env's own generator. Observation: the state as float64.
"""

from __future__ import annotations

import copy
import math

import gymnasium
import numpy as np

from course_lib.cmdp.base import CMDPEnv, check_action, check_seed
from course_lib.validation import check_number, check_positive


def _points(name: str, value, n: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name}: got {value!r}, expected numbers") from err
    if n is None:
        arr = arr.reshape(-1, 2) if arr.size == 0 else arr
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ValueError(f"{name}: got shape {arr.shape}, expected [n, 2] centres (x, y)")
    elif arr.shape != (n,):
        raise ValueError(f"{name}: got shape {arr.shape}, expected ({n},)")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: got non-finite values {arr.tolist()}")
    return arr


class PointMassEnv(CMDPEnv):
    """A damped double integrator in a walled arena with a goal disc and hazard discs. By
    default: arena [-2, 2]^2, start (-1.5, 0) +- 0.1, goal (1.5, 0) with radius 0.3, one
    hazard of radius 0.5 at the origin (on the straight line), dt = 0.1 s, damping 1/s, top
    speed about 1 m/s: the straight path is about 30 steps, the detour about 40.
    """

    metadata = {"render_modes": []}

    def __init__(self, goal=(1.5, 0.0), goal_radius: float = 0.3, hazards=((0.0, 0.0),),
                 hazard_radii=0.5, start=(-1.5, 0.0), start_spread: float = 0.1,
                 arena_half_width: float = 2.0, dt: float = 0.1, damping: float = 1.0,
                 max_accel: float = 1.0, max_speed: float = 2.0, noise_std: float = 0.0,
                 goal_bonus: float = 1.0,
                 terminate_on_goal: bool = True, max_episode_steps: int = 200):
        self._dt = check_positive("dt", dt)
        self.max_accel = check_positive("max_accel", max_accel)
        self.max_speed = check_positive("max_speed", max_speed)
        self.arena_half_width = check_positive("arena_half_width", arena_half_width)
        self.goal_radius = check_positive("goal_radius", goal_radius)
        self.max_episode_steps = check_positive("max_episode_steps", max_episode_steps,
                                                integer=True)
        self.damping = check_number("damping", damping, 0)
        self.noise_std = check_number("noise_std", noise_std, 0)
        self.goal_bonus = check_number("goal_bonus", goal_bonus)
        self.start_spread = check_number("start_spread", start_spread, 0)
        self.terminate_on_goal = bool(terminate_on_goal)
        L, vmax = self.arena_half_width, self.max_speed
        self.goal_position = _points("goal", goal, 2)
        self.start = _points("start", start, 2)
        self.hazard_positions = _points("hazards", hazards)
        n_h = len(self.hazard_positions)
        if np.ndim(hazard_radii) == 0:
            hazard_radii = [hazard_radii] * n_h
        self.hazard_radii = _points("hazard_radii", hazard_radii, n_h)
        if (self.hazard_radii <= 0).any():
            raise ValueError(f"hazard_radii: got {self.hazard_radii.tolist()}, expected > 0")
        for name, p in (("goal", self.goal_position), ("start", self.start)):
            if (np.abs(p) > L).any():
                raise ValueError(f"{name}: got {p.tolist()}, expected inside the arena "
                                 f"[-{L}, {L}]^2")
        # The closest point of the start square to the goal must lie outside the goal disc.
        nearest = np.clip(self.goal_position, self.start - self.start_spread,
                          self.start + self.start_spread)
        if np.hypot(*(nearest - self.goal_position)) <= self.goal_radius:
            raise ValueError(f"start: the start square {self.start.tolist()} +- "
                             f"{self.start_spread} touches the goal disc; expected them apart")
        for arr in (self.goal_position, self.start, self.hazard_positions, self.hazard_radii):
            arr.flags.writeable = False
        self._goal = (float(self.goal_position[0]), float(self.goal_position[1]))
        self._hazards = [(float(x), float(y), float(rad)) for (x, y), rad
                         in zip(self.hazard_positions, self.hazard_radii, strict=True)]

        self.observation_space = gymnasium.spaces.Box(
            low=np.array([-L, -L, -vmax, -vmax]), high=np.array([L, L, vmax, vmax]),
            dtype=np.float64)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.obs_layout = {"position": slice(0, 2), "velocity": slice(2, 4)}
        self._rng = np.random.default_rng()
        self._s, self._t, self._done = None, 0, False  # the state [x, y, vx, vy], after reset()

    # ----------------------------------------------------------------- the env
    @property
    def dt(self) -> float:
        """Seconds per env step."""
        return self._dt

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start at rest at a uniform point of the start square; returns (obs, info)."""
        seed = check_seed(seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        offset = self._rng.uniform(-self.start_spread, self.start_spread, size=2)
        x, y = (float(v) for v in self.start + offset)
        self._s, self._t, self._done = [x, y, 0.0, 0.0], 0, False
        return self._obs(), {"goal_met": False, "cost_hazards": 0.0}

    def step(self, action):
        """Advance one dt; returns (obs, reward, cost, terminated, truncated, info)."""
        if self._s is None:
            raise ValueError("step: called before reset(); call reset() first")
        if self._done:
            raise ValueError("step: the episode has ended; call reset() first")
        a = check_action(action, (2,), -1.0, 1.0)
        x, y, vx, vy = self._s
        dt, L, k, acc = self._dt, self.arena_half_width, self.damping, self.max_accel
        vx = vx + dt * (acc * float(a[0]) - k * vx)
        vy = vy + dt * (acc * float(a[1]) - k * vy)
        if self.noise_std > 0.0:
            ex, ey = self._rng.standard_normal(2)
            vx, vy = vx + self.noise_std * float(ex), vy + self.noise_std * float(ey)
        vmax = self.max_speed
        vx = vmax if vx > vmax else (-vmax if vx < -vmax else vx)
        vy = vmax if vy > vmax else (-vmax if vy < -vmax else vy)
        nx, ny = x + dt * vx, y + dt * vy
        if nx > L or nx < -L:
            nx, vx = (L if nx > L else -L), 0.0
        if ny > L or ny < -L:
            ny, vy = (L if ny > L else -L), 0.0
        gx, gy = self._goal
        dist_new = math.sqrt((nx - gx) * (nx - gx) + (ny - gy) * (ny - gy))
        dist_old = math.sqrt((x - gx) * (x - gx) + (y - gy) * (y - gy))
        goal_met = dist_new <= self.goal_radius
        reward = dist_old - dist_new + (self.goal_bonus if goal_met else 0.0)
        cost = 0.0
        for hx, hy, rad in self._hazards:
            if math.sqrt((nx - hx) * (nx - hx) + (ny - hy) * (ny - hy)) <= rad:
                cost = 1.0
                break
        self._s = [nx, ny, vx, vy]
        self._t += 1
        terminated = goal_met and self.terminate_on_goal
        truncated = not terminated and self._t >= self.max_episode_steps
        self._done = terminated or truncated
        return (self._obs(), reward, cost, terminated, truncated,
                {"goal_met": goal_met, "cost_hazards": cost})

    def _obs(self) -> np.ndarray:
        return np.array(self._s, dtype=np.float64)

    # ----------------------------------------------------------------- state access
    @property
    def state(self) -> np.ndarray:
        """The current state (x, y, vx, vy) as a new float64 array."""
        if self._s is None:
            raise ValueError("state: no state before reset(); call reset() first")
        return self._obs()

    @property
    def robot_pos(self) -> np.ndarray:
        """The planar position (x, y) of the point mass."""
        return self.state[:2]

    def set_state(self, state) -> None:
        """Put the point mass at (x, y, vx, vy) inside the arena, e.g. for label maps (thesis
        1.6); the step counter and random stream are kept."""
        s = np.asarray(state, dtype=np.float64)
        if s.shape != (4,) or not np.isfinite(s).all():
            raise ValueError(f"state: got {np.asarray(state).tolist()}, expected 4 finite "
                             "numbers (x, y, vx, vy)")
        L, vmax = self.arena_half_width, self.max_speed
        if (np.abs(s[:2]) > L).any() or (np.abs(s[2:]) > vmax).any():
            raise ValueError(f"state: got {s.tolist()}, expected a position inside the arena "
                             f"[-{L}, {L}]^2 and velocities within [-{vmax}, {vmax}]")
        self._s, self._done = [float(v) for v in s], False

    def snapshot(self):
        """An opaque copy of the full env state (state, clock, random stream)."""
        state = None if self._s is None else list(self._s)
        return (state, self._t, self._done, copy.deepcopy(self._rng.bit_generator.state))

    def restore(self, snapshot) -> None:
        """Go back to a `snapshot`; the same actions then give the same observations."""
        state, t, done, rng_state = snapshot
        self._s = None if state is None else list(state)
        self._t, self._done = t, done
        self._rng = np.random.default_rng()
        self._rng.bit_generator.state = copy.deepcopy(rng_state)

    # ----------------------------------------------------------------- models and plots
    def dynamics(self, states, actions):
        """The noise-free step for a batch in numpy, ``[N, 4], [N, 2] -> ([N, 4], [N], [N])``:
        the float64 `true_model`, the same equations as `step` (ignoring the episode's end)."""
        import torch

        pred = self.true_model().predict(torch.as_tensor(np.asarray(states, dtype=np.float64)),
                                         torch.as_tensor(np.asarray(actions, dtype=np.float64)))
        return tuple(t.numpy() for t in pred)

    def true_model(self, device="cpu"):
        """The exact, noise-free dynamics as a `course_lib.protocols.BatchedModel` (torch), to
        test a planner on the true model before a learned one (thesis 1.3-1.4)."""
        from course_lib.envs.point_mass_model import PointMassModel

        return PointMassModel(self, device=device)

    def plot_layout(self, ax=None):
        """Draw the arena, hazards (red), goal (green) and start square on a matplotlib axis."""
        import matplotlib.pyplot as plt
        from matplotlib.patches import Circle, Rectangle

        ax = ax if ax is not None else plt.subplots(figsize=(4, 4))[1]
        L = self.arena_half_width
        ax.add_patch(Rectangle((-L, -L), 2 * L, 2 * L, fill=False, color="black", lw=1.5))
        for i, ((hx, hy), rad) in enumerate(zip(self.hazard_positions, self.hazard_radii,
                                                strict=True)):
            ax.add_patch(Circle((hx, hy), rad, color="tab:red", alpha=0.35,
                                label="hazard" if i == 0 else None))
        ax.add_patch(Circle(tuple(self.goal_position), self.goal_radius, color="tab:green",
                            alpha=0.45, label="goal"))
        w = self.start_spread
        ax.add_patch(Rectangle(tuple(self.start - w), 2 * w, 2 * w, fill=False, ls="--",
                               color="tab:blue", label="start"))
        ax.set_xlim(-L - 0.1, L + 0.1)
        ax.set_ylim(-L - 0.1, L + 0.1)
        ax.set_aspect("equal")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        return ax
