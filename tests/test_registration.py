"""Every registered id works through both forms: course_lib.make (6-tuple) and
gymnasium.make (5-tuple, cost in info), and passes Gymnasium's own checker."""

import gymnasium
import pytest
from gymnasium.utils.env_checker import check_env

import course_lib


@pytest.mark.parametrize("env_id", course_lib.ENV_IDS)
def test_both_forms(env_id):
    cmdp = course_lib.make(env_id)
    cmdp.reset(seed=0)
    assert len(cmdp.step(cmdp.action_space.sample())) == 6
    env = gymnasium.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(info["cost"], float)
    assert env.spec.max_episode_steps in (200, 1000)


def test_unknown_id_lists_the_valid_ones():
    with pytest.raises(ValueError, match="SafeCarGoal1"):
        course_lib.make("course_lib/Nope-v0")
