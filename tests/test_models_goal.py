"""The model on the thesis's task: random-action data from SafeCarGoal1 (thesis 3.3).

A model that learned something must predict the next observation better than the "no
change" guess s_{t+1} = s_t, the natural baseline for a delta-state model (eq. 5).
"""

import numpy as np
import pytest

import course_lib
from course_lib.models import (
    DynamicsModel,
    ModelConfig,
    collect_random,
    multi_step_error,
    split_indices,
)

pytest.importorskip("course_lib.envs.goal")




@pytest.fixture(scope="module")
def car_data():
    env = course_lib.make("course_lib/SafeCarGoal1-v0")
    return env, collect_random(env, n_steps=5000, seed=0, progress=False)


def test_car_model_beats_no_change_baseline(car_data):
    env, buf = car_data
    assert buf.arrays().states.shape == (5000, 72)
    model = DynamicsModel(72, 2, ModelConfig(hidden_sizes=(128, 128), lr=1e-3, epochs=15))
    curve = model.fit(buf, progress=False)
    assert curve.test_rmse_state[-1] < 0.8 * curve.baseline_rmse_state
    assert curve.test_state[-1] < 0.8  # standardised: better than a constant mean delta
    # the entries the planner leans on most, the velocities, are predicted well too
    t = buf.arrays()
    _, test = split_indices(5000, model.config.test_fraction, model.config.seed)  # fit's split
    vel = env.obs_layout["velocimeter"]
    pred = model.predict_numpy(t.states[test], t.actions[test])[0]
    err = np.sqrt(np.mean((pred[:, vel] - t.next_states[test][:, vel]) ** 2))
    base = np.sqrt(np.mean((t.states[test][:, vel] - t.next_states[test][:, vel]) ** 2))
    assert err < 0.8 * base
    errors = multi_step_error(model, buf, horizon=5, n_starts=200)
    assert errors.shape == (5,) and np.isfinite(errors).all()
