"""The point mass's exact dynamics as a batched torch model (thesis 1.2-1.4): a model
known to be right, to test a planner on before it meets a learned one. Build it with
``env.true_model(device)``; it copies the env's constants, so later changes do not leak in.
"""

from __future__ import annotations

import torch

from course_lib.protocols import Prediction


class PointMassModel:
    """s_{t+1}, r_t, c_t of `PointMassEnv.step` (noise-free) for a batch, exactly: states
    ``[..., 4]`` and actions ``[..., 2]`` with the same leading shape (``[N]`` or ``[E, N]``),
    in the dtype of ``states`` (float64 reproduces ``env.step`` to the last bit). The
    episode's end is not modelled: a state in the goal disc earns the bonus every step."""

    state_dim = 4
    action_dim = 2
    n_members = 1

    def __init__(self, env, device="cpu"):
        self.device = torch.device(device)
        for name in ("dt", "damping", "max_accel", "max_speed", "arena_half_width",
                     "goal_radius", "goal_bonus"):  # copied: later changes to the env stay out
            setattr(self, name, getattr(env, name))
        self._goal = torch.tensor(env.goal_position.tolist(), dtype=torch.float64)
        self._hazards = torch.tensor(env.hazard_positions.tolist(),
                                     dtype=torch.float64).reshape(-1, 2)
        self._radii = torch.tensor(env.hazard_radii.tolist(), dtype=torch.float64)
        self._cache: dict[tuple, tuple[torch.Tensor, ...]] = {}

    def _constants(self, dtype):
        key = (dtype, self.device)
        if key not in self._cache:
            self._cache[key] = tuple(t.to(device=self.device, dtype=dtype)
                                     for t in (self._goal, self._hazards, self._radii))
        return self._cache[key]

    def predict(self, states: torch.Tensor, actions: torch.Tensor) -> Prediction:
        """One exact step for the whole batch: (next_states, rewards, costs)."""
        if not torch.is_tensor(states):
            states = torch.as_tensor(states, dtype=torch.float32, device=self.device)
        if not states.is_floating_point():
            raise ValueError(f"states: got dtype {states.dtype}, expected a floating dtype")
        actions = torch.as_tensor(actions, dtype=states.dtype, device=states.device)
        if states.shape[-1:] != (4,) or actions.shape != states.shape[:-1] + (2,):
            raise ValueError(f"states, actions: got shapes {tuple(states.shape)} and "
                             f"{tuple(actions.shape)}, expected [..., 4] and [..., 2] with the "
                             "same leading shape")
        goal, hazards, radii = self._constants(states.dtype)
        dt, L = self.dt, self.arena_half_width
        a = actions.clamp(-1.0, 1.0)
        pos, vel = states[..., :2], states[..., 2:]
        vel = vel + dt * (self.max_accel * a - self.damping * vel)  # damped double integrator
        vel = vel.clamp(-self.max_speed, self.max_speed)
        pos_free = pos + dt * vel
        pos_next = pos_free.clamp(-L, L)
        vel = torch.where(pos_next != pos_free, torch.zeros_like(vel), vel)  # inelastic walls
        d_old = torch.sqrt((pos[..., 0] - goal[0]) ** 2 + (pos[..., 1] - goal[1]) ** 2)
        d_new = torch.sqrt((pos_next[..., 0] - goal[0]) ** 2 + (pos_next[..., 1] - goal[1]) ** 2)
        rewards = d_old - d_new + self.goal_bonus * (d_new <= self.goal_radius).to(states.dtype)
        if len(radii):
            diff = pos_next[..., None, :] - hazards  # [..., n_hazards, 2]
            dist = torch.sqrt(diff[..., 0] ** 2 + diff[..., 1] ** 2)
            costs = (dist <= radii).any(dim=-1).to(states.dtype)
        else:
            costs = torch.zeros_like(rewards)
        return Prediction(torch.cat([pos_next, vel], dim=-1), rewards, costs)

    def __repr__(self) -> str:
        return f"PointMassModel(dt={self.dt}, device={self.device})"
