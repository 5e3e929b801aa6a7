"""Applies the last action of each plan instead of the first.
FAILS: test_applies_the_first_action, test_episode_matches_reference
PASSES: test_replans_every_step_from_the_new_observation, test_stops_when_the_episode_ends
"""

import numpy as np


def mpc_episode(env, plan, seed, max_steps):
    obs, _ = env.reset(seed=seed)
    ep_return = ep_cost = 0.0
    for t in range(max_steps):
        obs, reward, cost, terminated, truncated, _ = env.step(np.asarray(plan(obs))[-1])
        ep_return += reward
        ep_cost += cost
        if terminated or truncated:
            return ep_return, ep_cost, t + 1
    return ep_return, ep_cost, max_steps
