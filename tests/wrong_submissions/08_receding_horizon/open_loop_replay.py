"""Plans once and replays the whole open-loop sequence, replanning only when it runs out.
FAILS: test_replans_every_step_from_the_new_observation, test_episode_matches_reference, test_applies_the_first_action
PASSES: test_stops_when_the_episode_ends, test_return_and_cost_are_the_sums
"""

import numpy as np


def mpc_episode(env, plan, seed, max_steps):
    obs, _ = env.reset(seed=seed)
    ep_return = ep_cost = 0.0
    queue = []
    for t in range(max_steps):
        if not queue:
            queue = list(np.asarray(plan(obs)))
        obs, reward, cost, terminated, truncated, _ = env.step(queue.pop(0))
        ep_return += reward
        ep_cost += cost
        if terminated or truncated:
            return ep_return, ep_cost, t + 1
    return ep_return, ep_cost, max_steps
