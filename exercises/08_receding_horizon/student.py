"""Exercise 8: the receding-horizon loop of model predictive control (thesis 1.3, 3.3).

At every step MPC plans a whole sequence of H actions from the state it observes, applies
only the first action, observes where that led, and plans again. Fill in the function.

Run `pytest exercises/08_receding_horizon` to grade this file.
"""

import numpy as np


def mpc_episode(env, plan, seed: int, max_steps: int):
    """Run one episode of MPC and return (ep_return, ep_cost, n_steps).

    env: a CMDP env with the 6-tuple step (e.g. ``course_lib.make("course_lib/PointMass-v0")``):
        ``obs, info = env.reset(seed=seed)``;
        ``obs, reward, cost, terminated, truncated, info = env.step(action)``.
    plan: a function ``plan(obs) -> sequence`` of shape [H, A], the planned actions
        a_t, ..., a_{t+H-1} from the state ``obs`` (a random-shooting or CEM planner).
    seed: passed to ``env.reset`` so that the episode can be replayed.
    max_steps: stop after this many steps even if the episode has not ended.

    ep_return and ep_cost are the sums of the rewards and of the costs (J_r and J_c of the
    episode, undiscounted); n_steps is the number of ``env.step`` calls.
    Hint (thesis 1.3): the episode ends when ``terminated`` or ``truncated`` is True (the env
    must not be stepped after that) or after max_steps steps. Plan again at *every* step from
    the newest observation; the remaining H - 1 planned actions are thrown away.
    """
    raise NotImplementedError("mpc_episode")
