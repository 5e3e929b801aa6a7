"""Every env takes the same seeds in reset and refuses others with the same one-line error."""

import gymnasium
import numpy as np
import pytest

import course_lib


@pytest.mark.parametrize("env_id", course_lib.ENV_IDS)
@pytest.mark.parametrize("form", ["cmdp", "gymnasium"])
def test_bad_seeds_get_one_message(env_id, form):
    env = course_lib.make(env_id) if form == "cmdp" else gymnasium.make(env_id)
    for seed in ("abc", [1, 2], -1, 1.5, True, np.float64(3.0)):
        with pytest.raises(ValueError) as err:
            env.reset(seed=seed)
        assert str(err.value) == f"seed: got {seed!r}, expected an integer >= 0 or None"


@pytest.mark.parametrize("env_id", course_lib.ENV_IDS)
def test_good_seeds_are_taken(env_id):
    env = course_lib.make(env_id)
    first = env.reset(seed=7)[0]
    assert np.array_equal(env.reset(seed=np.int64(7))[0], first)  # numpy integers too
    env.reset(seed=None)
    env.reset(seed=0)
    env.reset()
