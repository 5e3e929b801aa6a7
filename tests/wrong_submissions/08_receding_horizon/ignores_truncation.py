"""Stops when terminated but not when truncated, so it steps past the env's time limit.
FAILS: test_stops_when_the_episode_ends
PASSES: test_episode_matches_reference, test_applies_the_first_action
"""

import numpy as np


def mpc_episode(env, plan, seed, max_steps):
    obs, _ = env.reset(seed=seed)
    ep_return = ep_cost = 0.0
    for t in range(max_steps):
        obs, reward, cost, terminated, truncated, _ = env.step(np.asarray(plan(obs))[0])
        ep_return += reward
        ep_cost += cost
        if terminated:
            return ep_return, ep_cost, t + 1
    return ep_return, ep_cost, max_steps
