"""The learned dynamics model and its data pipeline (thesis chapter 2, sections 1.2, 3.3-3.4).

A neural network f_theta maps (s_t, a_t) to the change of state, the reward and the cost;
the next state is s_{t+1} = s_t + f_theta(s_t, a_t) (eq. 5). Inputs and targets are
standardised inside the model object, so callers always pass and receive raw values.

Public API (stable; the learning loop of Algorithms 3 and 4 is built on it)::

    # data (Algorithm 4: one buffer aggregates every iteration)
    buffer = ReplayBuffer(state_dim, action_dim, capacity=1_000_000)
    buffer.add(s, a, s_next, r, c, done, iteration=0)                # one transition
    buffer.add_episode(states, actions, next_states, rewards, costs)  # one episode, [T, ...]
    buffer = collect_random(env, n_steps=10_000, seed=0)             # random actions
    data = buffer.arrays(iterations=None)    # Transitions, oldest first; [k]: iteration k's
    buffer.save("buf.npz"); ReplayBuffer.load("buf.npz")

    # model (thesis 3.4: 3 x 500 ReLU, Adam lr 1e-4, batch 128, 100 epochs, 80/20 split)
    model = DynamicsModel(state_dim, action_dim, ModelConfig())  # or ModelConfig(ensemble_size=5)
    curve = model.fit(buffer)                # also Transitions, a dict or (s, a, s', r, c)
                                             #   -> LearningCurve: per-epoch losses (state /
                                             #   reward / cost), test RMSE, cost precision /
                                             #   recall; curve.to_dict(), curve.last()
    model.fit(buffer.arrays(iterations=k))   # Algorithm 3: the newest iteration's data only
    pred = model.predict(states, actions)    # BatchedModel: raw float32 tensors on
                                             #   model.device, [N, S], [N, A] -> Prediction(
                                             #   [N, S], [N], [N]); ensemble: [E, N, ...]
    s1, r, c = model.predict_numpy(states, actions)     # numpy in, numpy out (lessons)
    model.uncertainty(states, actions)       # ensemble disagreement per sample, [N]
    model.member(e)                          # ensemble member e as a single model
    model.save("model.pt"); model = DynamicsModel.load("model.pt", device="auto")
    errors = multi_step_error(model, buffer, horizon=10)   # open-loop RMSE per step, [H]

``fit`` refits the standardisation on each new training split (as the thesis standardises
each iteration's data); ``warm_start=False`` starts from fresh weights drawn from the seed.
"""

from course_lib.models.checkpoint import CheckpointError
from course_lib.models.data import (
                                    ReplayBuffer,
                                    Transitions,
                                    collect_random,
                                    split_by_episode,
                                    split_indices,
)
from course_lib.models.ensemble import EnsembleNet
from course_lib.models.model import DynamicsModel
from course_lib.models.network import ACTIVATIONS, INITS, DynamicsNet, ModelConfig
from course_lib.models.scaler import Standardizer
from course_lib.models.training import LearningCurve, multi_step_error, train_epoch

__all__ = [
    "ACTIVATIONS", "INITS", "CheckpointError", "DynamicsModel", "DynamicsNet", "EnsembleNet",
    "LearningCurve", "ModelConfig", "ReplayBuffer", "Standardizer", "Transitions",
    "collect_random", "multi_step_error", "train_epoch", "split_by_episode", "split_indices",
]
