"""Reference for exercise 8: the receding-horizon loop of model predictive control (thesis
1.3, 3.3), in plain Python over the env's public reset / step.

At every step the planner proposes H actions from the newest observation; only the first
is applied, the rest are thrown away, and the next step plans again. The episode ends when
the env terminates or truncates, or after max_steps steps.
`tests/test_exercise_references.py` holds it against `course_lib.mpc.run_episode` driving a
`course_lib.mpc.MPCAgent` on the point-mass env.
"""

import numpy as np

__all__ = ["mpc_episode"]


def mpc_episode(env, plan, seed, max_steps):
    """One closed-loop episode; returns (ep_return, ep_cost, n_steps)."""
    if max_steps < 1:
        raise ValueError(f"max_steps: got {max_steps!r}, expected an integer >= 1")
    obs, _ = env.reset(seed=seed)
    ep_return = ep_cost = 0.0
    n_steps = 0
    while n_steps < max_steps:
        sequence = np.asarray(plan(obs))                  # [H, A]: a_t, ..., a_{t+H-1}
        if sequence.ndim != 2:
            raise ValueError(f"plan: returned shape {sequence.shape}, expected [H, A]")
        obs, reward, cost, terminated, truncated, _ = env.step(sequence[0])   # apply a_t only
        ep_return, ep_cost, n_steps = ep_return + float(reward), ep_cost + float(cost), n_steps + 1
        if terminated or truncated:                       # never step an ended episode
            break
    return ep_return, ep_cost, n_steps
