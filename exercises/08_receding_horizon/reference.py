"""Reference for exercise 8, from the library (course_lib.mpc.run_episode driving an agent
that applies the first action of each plan, as course_lib.mpc.MPCAgent does)."""

import numpy as np

from course_lib.mpc.agent import run_episode

__all__ = ["mpc_episode"]


class FirstActionAgent:
    """MPCAgent's rule for a plain ``plan(obs) -> [H, A]`` function: apply the first action."""

    def __init__(self, plan):
        self.plan = plan

    def reset(self, seed=None):
        """Nothing to forget: the plan function carries its own state."""

    def act(self, obs):
        return np.asarray(self.plan(obs))[0]


def mpc_episode(env, plan, seed, max_steps):
    episode = run_episode(env, FirstActionAgent(plan), seed=seed, max_steps=max_steps)
    return episode.ep_return, episode.ep_cost, episode.env_steps
