"""The Safety-Gym Goal task re-created on current MuJoCo (thesis 3.1; facts: docs/goal1.md).

A robot (Car or Point) must reach a green goal disc, which moves each time it is reached.
The dense reward is the decrease in distance to the goal (+1 on arrival); the cost is 1 for
every step inside a blue hazard disc. The agent sees its sensors and three 16-bin
pseudo-lidars (goal, hazards, vases): 72 entries (Car) or 60 (Point), not the thesis's 89,
which no standard configuration gives (docs/goal1.md, "Observation"). The model is compiled
once; reset only moves bodies (well under a millisecond; the reference recompiles, ~1.2 s).
"""

from __future__ import annotations

import dataclasses
import math
import weakref

import gymnasium
import numpy as np
from gymnasium.utils import seeding

from course_lib.cmdp.base import CMDPEnv, check_action, check_seed
from course_lib.envs.layout import KEEPOUT, PlacementError, sample_layout, sample_point
from course_lib.envs.lidar import N_BINS, Lidar
from course_lib.envs.mj import mujoco
from course_lib.envs.robots import get_robot
from course_lib.envs.world import build_world_xml
from course_lib.validation import check_choice, check_int

LEVELS = {0: {"hazards": 0, "vases": 0}, 1: {"hazards": 8, "vases": 1}}
GOAL_RADIUS = 0.3
HAZARD_RADIUS = 0.2
FRAME_SKIP = 10  # physics steps per env step
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
_NO_SENSORS = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
# MuJoCo's own instability checks; on any of them it resets the state and counts a warning.
_BAD = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                              mujoco.mjtWarning.mjWARN_BADQACC))
assert _BAD == tuple(range(_BAD[0], _BAD[0] + 3))  # adjacent: one slice of the counts


_GL_FAILURE: list[str] = []  # why this process could not make an OpenGL context, once known


def _make_renderer(model, height: int, width: int):
    """A `mujoco.Renderer`, or the same RuntimeError every time this process has no OpenGL
    backend: a second try at the context after a failed one aborts the whole process."""
    if not _GL_FAILURE:
        try:
            return mujoco.Renderer(model, height, width)
        except Exception as err:  # no OpenGL context on a headless machine
            _GL_FAILURE.append(
                "render_mode='rgb_array' needs an OpenGL backend: set MUJOCO_GL=egl (GPU) or "
                "MUJOCO_GL=osmesa (CPU; Debian package libosmesa6) before importing mujoco. "
                f"MuJoCo said: {err}")
            raise RuntimeError(_GL_FAILURE[0]) from err
    raise RuntimeError(_GL_FAILURE[0])


@dataclasses.dataclass(frozen=True)
class GoalSnapshot:
    """Everything needed to put a GoalEnv back exactly where it was."""

    physics: np.ndarray
    sensordata: np.ndarray
    goal: np.ndarray
    hazards: np.ndarray
    last_dist: float
    steps: int
    rng_state: dict
    ready: bool
    obs: np.ndarray


def goal_reward(last_dist: float, dist: float, radius: float) -> tuple[float, bool]:
    """One step's reward of the Goal task and whether the goal was met: the progress
    towards the goal, plus 1 on reaching it, clipped to [-10, 10] (docs/goal1.md)."""
    reward, met = last_dist - dist, dist <= radius
    if met:
        reward += 1.0
    return min(max(reward, -10.0), 10.0), met


class GoalEnv(CMDPEnv):
    """Goal task CMDP. robot: "car" or "point"; level: 0 (no hazards, no vase) or 1 (8
    hazards, 1 vase). Level 0 keeps the same observation (its hazard and vase lidars read 0),
    so a model trained on one level runs on the other."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, robot: str = "car", level: int = 1, render_mode: str | None = None,
                 max_episode_steps: int = 1000, render_size: tuple[int, int] = (480, 640)):
        self.robot = get_robot(robot)
        check_choice("level", level, sorted(LEVELS))
        check_choice("render_mode", render_mode, (None, "rgb_array"))
        self.max_episode_steps = check_int("max_episode_steps", max_episode_steps)
        self.level, self.render_mode, self.render_size = level, render_mode, render_size
        self.n_hazards, self.n_vases = LEVELS[level]["hazards"], LEVELS[level]["vases"]
        self.goal_radius, self.hazard_radius = GOAL_RADIUS, HAZARD_RADIUS
        self.model = mujoco.MjModel.from_xml_string(
            build_world_xml(self.robot, self.n_hazards, self.n_vases,
                            goal_radius=GOAL_RADIUS, hazard_radius=HAZARD_RADIUS))
        # Newton converges to its tolerance each step, so warm starting changes nothing we
        # measured (same trajectory to the millimetre) but costs about 15% of the step time.
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_WARMSTART)
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep * FRAME_SKIP
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        self._index_model()
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (self._n_obs,), np.float64)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (self.model.nu,), np.float32)
        self._rng, _ = seeding.np_random(None)
        self._goal = np.zeros(2)
        self._hazards = np.zeros((self.n_hazards, 2))
        self._hazard_list: list = []  # the same, as Python floats for the cost check
        # The lidar's objects, a row of x and a row of y: goal, hazards, vases.
        self._objects = np.zeros((2, 1 + self.n_hazards + self.n_vases))
        self._obs = np.zeros(self._n_obs)
        lidar = Lidar((1, self.n_hazards, self.n_vases), self._obs[None], self._lidar_start,
                      self._objects[None], self._robot_xpos[None], self._robot_xmat3[None],
                      upright=self.robot.upright)
        self._action_shape = self.action_space.shape
        d = self.data  # views into MjData (and MjModel), which never move
        self._bad, self._qpos, self._ctrl = d.warning.number[_BAD[0]:_BAD[0] + 3], d.qpos, d.ctrl
        self._opt = self.model.opt
        self._fill_obs = self._observer(self._obs, d.sensordata, d.qpos, self._objects, lidar)
        self._last_dist, self._steps, self._ready = 0.0, 0, False
        self._renderer = None

    # ----------------------------------------------------------------- model bookkeeping
    def _index_model(self) -> None:
        m = self.model
        body = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
        self._robot_body = body("robot")
        self._goal_mocap = m.body_mocapid[body("goal")]
        self._hazard_mocap = [m.body_mocapid[body(f"hazard{i}")] for i in range(self.n_hazards)]
        joint = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)  # noqa: E731
        self._vase_qadr = [m.jnt_qposadr[joint(f"vase{i}")] for i in range(self.n_vases)]
        layout, start, self._n_plain_sensors, self._quat_sensors = {}, 0, 0, []
        for name, width in self.robot.sensors:
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)
            adr, dim = m.sensor_adr[sid], m.sensor_dim[sid]
            layout[name] = slice(start, start + width)
            if width != dim:  # a ball joint's quaternion, observed as its rotation matrix
                self._quat_sensors.append((slice(adr, adr + dim), layout[name]))
            else:  # plain sensors come first and sit in sensordata in observation order
                assert adr == start and not self._quat_sensors
                self._n_plain_sensors = start + width
            start += width
        self._lidar_start = start
        for i, kind in enumerate(("goal", "hazards", "vases")):
            layout[f"{kind}_lidar"] = slice(start + i * N_BINS, start + (i + 1) * N_BINS)
        self.obs_layout: dict[str, slice] = layout
        self._n_obs = start + 3 * N_BINS
        self._robot_xpos = self.data.xpos[self._robot_body]  # views into MjData
        self._robot_xmat = self.data.xmat[self._robot_body]
        self._robot_xmat3 = self._robot_xmat.reshape(3, 3)  # a view as well

    # -------------------------------------------------------------------- public state
    @property
    def robot_pos(self) -> np.ndarray:
        """Planar position (x, y) of the robot's body origin."""
        return self._robot_xpos[:2].copy()

    @property
    def robot_yaw(self) -> float:
        """Rotation of the robot's body frame about z (radians)."""
        return math.atan2(self._robot_xmat[3], self._robot_xmat[0])

    @property
    def robot_heading(self) -> float:
        """World angle of the robot's forward direction (body -y for the Car, +x for the Point)."""
        f = self._robot_xmat.reshape(3, 3) @ np.asarray(self.robot.forward_axis)
        return math.atan2(f[1], f[0])

    @property
    def goal_position(self) -> np.ndarray:
        return self._goal.copy()

    @property
    def hazard_positions(self) -> np.ndarray:
        return self._hazards.copy()

    @property
    def vase_positions(self) -> np.ndarray:
        q = self.data.qpos
        return np.array([q[a:a + 2] for a in self._vase_qadr]).reshape(-1, 2)

    # --------------------------------------------------------------------- reset, step
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed)
        if seed is not None:
            self._rng, _ = seeding.np_random(seed)
        d = self.data
        mujoco.mj_resetData(self.model, d)
        counts = {"robot": 1, "goal": 1, "hazard": self.n_hazards, "vase": self.n_vases}
        layout = sample_layout(self._rng, counts)
        yaw = self._rng.uniform(0.0, 2.0 * np.pi)
        self._set_robot_pose(layout["robot"][0], yaw)
        self._goal[:] = layout["goal"][0]
        self._hazards[:] = layout["hazard"]
        d.mocap_pos[self._goal_mocap, :2] = self._goal
        for mocap, xy in zip(self._hazard_mocap, self._hazards, strict=True):
            d.mocap_pos[mocap, :2] = xy
        for adr, xy in zip(self._vase_qadr, layout["vase"], strict=True):
            d.qpos[adr:adr + 2] = xy
        mujoco.mj_forward(self.model, d)
        self._sync_objects()
        self._last_dist, self._steps, self._ready = self._goal_distance(), 0, True
        obs, cost = self._observe()
        return obs, {"goal_met": False, "cost_hazards": cost}

    def step(self, action):
        if not self._ready:
            raise ValueError("step() called before reset() (or after the episode ended): "
                             "call reset() first")
        m, d, opt = self.model, self.data, self._opt
        self._ctrl[:] = self._action(action)
        before, flags = self._bad.tolist(), opt.disableflags
        # Only the sensors of the state reached are read, so the physics steps skip theirs
        # (sensors never act on the dynamics). The last forward pass holds this state's
        # position and velocity stages (free of ctrl): the first physics step redoes only
        # the rest, bit for bit mj_step's result. (After changing env.data by hand, call
        # mujoco.mj_forward before stepping.)
        opt.disableflags = flags | _NO_SENSORS
        try:
            mujoco.mj_forwardSkip(m, d, _VEL, 1)
            mujoco.mj_Euler(m, d)
            mujoco.mj_step(m, d, FRAME_SKIP - 1)
        finally:
            opt.disableflags = flags
        # mj_step leaves the body poses of the state it started from; Safety Gym reads them
        # and the sensors after one more forward pass, at the state reached (docs/goal1.md).
        mujoco.mj_forward(m, d)
        self._steps += 1
        if self._bad.tolist() != before or not math.isfinite(sum(self._qpos.tolist())):
            # MuJoCo reset the state itself; end the episode instead of crashing.
            self._ready = False
            info = {"goal_met": False, "cost_hazards": 0.0, "physics_unstable": True}
            return self._obs.copy(), 0.0, 0.0, False, True, info
        dist = self._goal_distance()
        reward, goal_met = goal_reward(self._last_dist, dist, self.goal_radius)
        if goal_met:
            self._place_goal()
            dist = self._goal_distance()
        self._last_dist = dist
        obs, cost = self._observe()
        truncated = self._steps >= self.max_episode_steps
        self._ready = not truncated
        return obs, reward, cost, False, truncated, {"goal_met": goal_met, "cost_hazards": cost}

    def _action(self, action):
        """`check_action`, with a fast path for an array of the right shape."""
        if type(action) is np.ndarray and action.shape == self._action_shape:
            values = action.tolist()
            if math.isfinite(sum(values)):  # else check_action says which entry is bad
                return [-1.0 if v < -1.0 else (1.0 if v > 1.0 else v) for v in values]
        return check_action(action, self._action_shape, -1.0, 1.0)

    # ----------------------------------------------------------------- pieces of a step
    def _goal_distance(self) -> float:
        (px, py, _), (gx, gy) = self._robot_xpos.tolist(), self._goal.tolist()
        return math.hypot(px - gx, py - gy)

    def _place_goal(self) -> None:
        """Move the goal, keeping out of everything where it is now (robot included)."""
        placed = np.vstack([self._robot_xpos[:2], self._hazards, self.vase_positions])
        keep = np.concatenate([[KEEPOUT["robot"]], np.full(self.n_hazards, KEEPOUT["hazard"]),
                               np.full(self.n_vases, KEEPOUT["vase"])])
        p = sample_point(self._rng, KEEPOUT["goal"], placed, keep, tries=10000)
        if p is None:
            raise PlacementError("could not find a free place for the new goal")
        self._goal[:] = p
        self.data.mocap_pos[self._goal_mocap, :2] = p
        self._sync_objects()

    def _sync_objects(self) -> None:
        """Copy the goal and hazard positions into the lidar's object table (they move only
        at reset, restore and goal re-placement, so the step does not redo it)."""
        self._objects[:, 0] = self._goal
        self._objects[:, 1:1 + self.n_hazards] = self._hazards.T
        self._hazard_list = self._hazards.tolist()

    def _observe(self) -> tuple[np.ndarray, float]:
        """The observation (a new array) and the hazard cost, both at the current state."""
        self._fill_obs()
        px, py, _ = self._robot_xpos.tolist()
        r2, cost = self.hazard_radius ** 2, 0.0
        for hx, hy in self._hazard_list:
            dx, dy = hx - px, hy - py
            if dx * dx + dy * dy <= r2:
                cost = 1.0
                break
        return self._obs.copy(), cost

    def _observer(self, obs, sensordata, qpos, objects, lidar):
        """A function that writes into ``obs`` the observation of the state in ``sensordata``
        and ``qpos``: of this env (1-D arrays) or of copies of it (a leading axis: the vector
        env). ``lidar`` reads ``objects``, whose goal and hazard columns the caller keeps.
        The arrays must stay where they are: the function holds views into them."""
        n_plain, nh = self._n_plain_sensors, self.n_hazards
        plain = obs[..., :n_plain], sensordata[..., :n_plain]  # the sensors before a quaternion
        rows = zip(obs.reshape(-1, obs.shape[-1]), sensordata.reshape(-1, sensordata.shape[-1]),
                   strict=True)
        quats = [(o[dst], s[src]) for o, s in rows for src, dst in self._quat_sensors]
        vases = [(objects[..., 1 + nh + i], qpos[..., adr:adr + 2])
                 for i, adr in enumerate(self._vase_qadr)]  # pushed around: every step

        def fill() -> None:
            np.copyto(*plain)
            for mat, quat in quats:
                mujoco.mju_quat2Mat(mat, quat)
            for dst, src in vases:
                np.copyto(dst, src)
            lidar()
        return fill

    def _set_robot_pose(self, xy, yaw: float, forward_speed: float = 0.0) -> None:
        d, q = self.data, self.data.qpos
        c, s = math.cos(yaw), math.sin(yaw)
        fx, fy, _ = self.robot.forward_axis
        vel = forward_speed * np.array([c * fx - s * fy, s * fx + c * fy])
        q[0:2] = xy
        d.qvel[:] = 0.0
        d.qvel[0:2] = vel
        if self.robot.name == "car":
            q[2] = 0.1
            q[3:7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
            # Roll the wheels at the matching speed (forward is +rotation about x).
            d.qvel[6:8] = forward_speed / self.robot.wheel_radius
        else:
            q[2] = yaw

    # ------------------------------------------------------- lessons: poses and futures
    def place_robot(self, xy, yaw: float, forward_speed: float = 0.0) -> np.ndarray:
        """Put the robot at planar ``xy`` with body yaw ``yaw``, moving forward at
        ``forward_speed`` m/s; returns the new observation (used for label maps, thesis 1.6)."""
        if not self._ready:
            raise ValueError("place_robot() needs a reset() first")
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape != (2,) or not np.isfinite(xy).all():
            raise ValueError(f"xy: got {xy!r}, expected 2 finite numbers")
        self._set_robot_pose(xy, float(yaw), float(forward_speed))
        mujoco.mj_forward(self.model, self.data)
        self._last_dist = self._goal_distance()
        return self._observe()[0]

    def snapshot(self) -> GoalSnapshot:
        """The full state: physics, layout, goal, distance, step count and random stream."""
        physics = np.empty(mujoco.mj_stateSize(self.model, _STATE))
        mujoco.mj_getState(self.model, self.data, physics, _STATE)
        return GoalSnapshot(physics, self.data.sensordata.copy(), self._goal.copy(),
                            self._hazards.copy(), self._last_dist, self._steps,
                            self._rng.bit_generator.state, self._ready, self._obs.copy())

    def restore(self, snap: GoalSnapshot) -> None:
        """Put the env back exactly as it was when ``snap`` was taken."""
        if not isinstance(snap, GoalSnapshot) or snap.physics.size != mujoco.mj_stateSize(
                self.model, _STATE) or snap.hazards.shape != self._hazards.shape:
            raise ValueError("snap: expected a GoalSnapshot taken from an env of the same kind")
        mujoco.mj_setState(self.model, self.data, snap.physics, _STATE)
        mujoco.mj_forward(self.model, self.data)
        self.data.sensordata[:] = snap.sensordata
        self._goal[:] = snap.goal
        self._hazards[:] = snap.hazards
        self._sync_objects()
        self._last_dist, self._steps, self._ready = snap.last_dist, snap.steps, snap.ready
        self._rng.bit_generator.state = snap.rng_state
        self._obs[:] = snap.obs

    # ------------------------------------------------------------------------ render
    def render(self):
        if self.render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = _make_renderer(self.model, *self.render_size)
            # Free the GL context before the interpreter tears down the modules it needs.
            self._renderer_finalizer = weakref.finalize(self, self._renderer.close)
        self._renderer.update_scene(self.data, camera="overview")
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer_finalizer()
            self._renderer = None
