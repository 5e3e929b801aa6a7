"""Grader for exercise 8 (the receding-horizon loop): the point-mass env with its exact model
and the library's random-shooting planner, compared with the reference's episode loop and
checked step by step (replanning from each new observation, first action applied, the end
of the episode respected)."""

import numpy as np
import pytest

import course_lib
from course_lib.planners import Objective, RandomShooting

H = 8


class RecordingEnv:
    """Passes every call to the env and records what went through it."""

    def __init__(self, env):
        self.env = env
        self.action_space, self.observation_space = env.action_space, env.observation_space
        self.observations, self.actions, self.rewards, self.costs = [], [], [], []
        self.ended = False

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.observations, self.seeds = [np.array(obs)], [*getattr(self, "seeds", []), seed]
        return obs, info

    def step(self, action):
        assert not self.ended, "env.step called after the episode ended (terminated or truncated)"
        obs, reward, cost, terminated, truncated, info = self.env.step(action)
        self.actions.append(np.array(action, dtype=np.float64))
        self.observations.append(np.array(obs))
        self.rewards.append(reward)
        self.costs.append(cost)
        self.ended = bool(terminated or truncated)
        return obs, reward, cost, terminated, truncated, info


class RecordingPlan:
    """A plan function that records the states it was asked about and the plans it gave."""

    def __init__(self, plan):
        self.plan, self.states, self.plans = plan, [], []

    def __call__(self, obs):
        self.states.append(np.array(obs, dtype=np.float64))
        seq = np.asarray(self.plan(obs))
        self.plans.append(seq.copy())
        return seq


def shooting_plan(env, seed=0):
    """The library's random shooting on the env's exact model: ``plan(obs) -> [H, A]``."""
    planner = RandomShooting(env.true_model(), env.action_space.low, env.action_space.high,
                             horizon=H, n_samples=64, objective=Objective(cost_penalty=1.0),
                             seed=seed)
    return lambda obs: planner.plan(obs)[1].chosen


def make_env(**kwargs):
    return course_lib.make("course_lib/PointMass-v0", **kwargs)


@pytest.mark.points(3)
def test_episode_matches_reference(submission, reference):
    for seed, max_steps in ((0, 100), (1, 25)):   # seed 0 reaches the goal (76 steps)
        got = submission.mpc_episode(make_env(), shooting_plan(make_env(), seed), seed, max_steps)
        want = reference.mpc_episode(make_env(), shooting_plan(make_env(), seed), seed, max_steps)
        assert len(got) == 3, "return (ep_return, ep_cost, n_steps)"
        assert int(got[2]) == want[2], f"seed {seed}: {got[2]} steps, expected {want[2]}"
        assert float(got[0]) == pytest.approx(want[0], abs=1e-6), f"seed {seed}: return"
        assert float(got[1]) == pytest.approx(want[1], abs=1e-6), f"seed {seed}: cost"


@pytest.mark.points(2)
def test_replans_every_step_from_the_new_observation(submission, reference):
    env, plan = RecordingEnv(make_env()), RecordingPlan(shooting_plan(make_env(), 2))
    _, _, n_steps = submission.mpc_episode(env, plan, 2, 30)
    assert env.seeds == [2], f"env.reset called with seeds {env.seeds}, expected once with 2"
    assert len(plan.states) == len(env.actions) == int(n_steps), (
        f"{len(plan.states)} plans for {len(env.actions)} steps: plan again at every step")
    for t, (asked, seen) in enumerate(zip(plan.states, env.observations, strict=False)):
        np.testing.assert_allclose(asked, seen, err_msg=(
            f"step {t}: planned from a state that is not the newest observation"))


@pytest.mark.points(2)
def test_applies_the_first_action(submission, reference):
    env, plan = RecordingEnv(make_env()), RecordingPlan(shooting_plan(make_env(), 3))
    submission.mpc_episode(env, plan, 3, 20)
    assert env.actions, "env.step was never called"
    for t, (applied, seq) in enumerate(zip(env.actions, plan.plans, strict=False)):
        np.testing.assert_allclose(applied, seq[0], atol=1e-6, err_msg=(
            f"step {t}: the action applied is not the first action of that step's plan"))


@pytest.mark.points(2)
def test_stops_when_the_episode_ends(submission, reference):
    def straight(obs):                                 # full thrust towards the goal
        return np.tile([1.0, 0.0], (H, 1))

    env = RecordingEnv(make_env())
    _, _, n = submission.mpc_episode(env, straight, 0, 200)
    assert env.ended and int(n) == len(env.actions) < 200, (
        f"the goal is reached after about 30 steps (terminated); {len(env.actions)} steps ran")
    env = RecordingEnv(make_env(max_episode_steps=12))
    _, _, n = submission.mpc_episode(env, lambda obs: np.zeros((H, 2)), 0, 100)
    assert int(n) == len(env.actions) == 12, f"truncated after 12 steps; {len(env.actions)} ran"
    env = RecordingEnv(make_env())
    _, _, n = submission.mpc_episode(env, lambda obs: np.zeros((H, 2)), 0, 7)
    assert int(n) == len(env.actions) == 7, f"max_steps = 7; {len(env.actions)} steps ran"
    env = RecordingEnv(make_env(max_episode_steps=400))
    _, _, n = submission.mpc_episode(env, lambda obs: np.zeros((H, 2)), 0, 300)
    assert int(n) == len(env.actions) == 300, f"max_steps = 300; {len(env.actions)} steps ran"


@pytest.mark.points(1)
def test_return_and_cost_are_the_sums(submission, reference):
    env = RecordingEnv(make_env())
    ep_return, ep_cost, _ = submission.mpc_episode(env, lambda obs: np.tile([1.0, 0.0], (H, 1)),
                                                   4, 200)
    assert sum(env.costs) > 0, "grader self-check: the straight path crosses the hazard"
    assert float(ep_return) == pytest.approx(sum(env.rewards), abs=1e-9), "ep_return = sum of rewards"
    assert float(ep_cost) == pytest.approx(sum(env.costs), abs=1e-9), "ep_cost = sum of costs"
