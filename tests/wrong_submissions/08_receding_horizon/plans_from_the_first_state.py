"""Replans every step, but always from the reset observation (never uses the new one).
FAILS: test_replans_every_step_from_the_new_observation, test_episode_matches_reference
PASSES: test_applies_the_first_action, test_return_and_cost_are_the_sums
"""

import numpy as np


def mpc_episode(env, plan, seed, max_steps):
    obs, _ = env.reset(seed=seed)
    ep_return = ep_cost = 0.0
    for t in range(max_steps):
        _, reward, cost, terminated, truncated, _ = env.step(np.asarray(plan(obs))[0])
        ep_return += reward
        ep_cost += cost
        if terminated or truncated:
            return ep_return, ep_cost, t + 1
    return ep_return, ep_cost, max_steps
