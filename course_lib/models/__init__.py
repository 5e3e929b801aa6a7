"""The learned dynamics model and its data pipeline (thesis chapter 2, sections 1.2, 3.3-3.4).

A neural network f_theta maps (s_t, a_t) to the change of state, the reward and the cost;
the next state is s_{t+1} = s_t + f_theta(s_t, a_t) (eq. 5). Inputs and targets are
standardised inside the model object, so callers always pass and receive raw values.

Public API (stable; the learning loop of Algorithms 3 and 4 is built on it)::

    from course_lib.models import DynamicsModel, ModelConfig, ReplayBuffer, collect_random

    # data (Algorithm 4: one buffer aggregates every iteration)
    buffer = ReplayBuffer(state_dim, action_dim, capacity=1_000_000)
    buffer.add(s, a, s_next, r, c, done, iteration=0)               # one transition
    buffer.add_episode(states, actions, next_states, rewards, costs,
                       dones=None, iteration=0)                      # one episode, [T, ...]
    buffer = collect_random(env, n_steps=10_000, seed=0, progress=True,
                            buffer=None, iteration=0)                # random actions, 6-tuple env
    data = buffer.arrays(iterations=None)    # Transitions(states, actions, next_states, rewards,
                                             #   costs, dones, episodes, iterations), oldest first;
                                             #   iterations=[k] keeps only iteration k's data
    len(buffer); buffer.save("buf.npz"); ReplayBuffer.load("buf.npz")

    # model (thesis 3.4: 3 x 500 ReLU, Adam lr 1e-4, batch 128, 100 epochs, 80/20 split)
    config = ModelConfig()                   # the thesis's numbers; ModelConfig(hidden_sizes=(64, 64),
                                             #   epochs=20, ensemble_size=5, cost_head="classifier")
    model = DynamicsModel(state_dim, action_dim, config)
    curve = model.fit(buffer_or_transitions, epochs=None, warm_start=True, progress=True)
                                             # -> LearningCurve: per-epoch train/test loss split into
                                             #    state / reward / cost, test RMSE (raw units),
                                             #    cost precision / recall; curve.to_dict() for JSON,
                                             #    curve.last() for the final epoch's numbers
    model.fit(buffer.arrays(iterations=k))   # Algorithm 3: the newest iteration's data only
                                             # (fit also takes a dict or a tuple (s, a, s', r, c))
    pred = model.predict(states, actions)    # BatchedModel protocol: raw float32 torch tensors on
                                             #   model.device, [N, S], [N, A] -> Prediction(
                                             #   next_states [N, S], rewards [N], costs [N]);
                                             #   ensemble: [E, N, S], [E, N], [E, N]
    s1, r, c = model.predict_numpy(states, actions)     # numpy in, numpy out (lessons)
    model.uncertainty(states, actions)       # ensemble disagreement per sample, [N]
    model.member(e)                          # ensemble member e as a single model
    model.save("model.pt"); model = DynamicsModel.load("model.pt", device="auto")
    errors = multi_step_error(model, buffer, horizon=10)   # open-loop RMSE per step, [H]

``model.state_dim``, ``model.action_dim``, ``model.n_members`` (E, 1 for a single network),
``model.device`` and ``model.config`` are attributes. ``fit`` refits the standardisation on the
new training split each call (as the thesis standardises each iteration's data) and, with
``warm_start=True``, continues from the current weights; ``warm_start=False`` starts from a
fresh initialisation drawn from the seed.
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
    "ACTIVATIONS",
    "INITS",
    "CheckpointError",
    "DynamicsModel",
    "DynamicsNet",
    "EnsembleNet",
    "LearningCurve",
    "ModelConfig",
    "ReplayBuffer",
    "Standardizer",
    "Transitions",
    "collect_random",
    "multi_step_error",
    "train_epoch",
    "split_by_episode",
    "split_indices",
]
