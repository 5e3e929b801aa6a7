"""Reference for exercise 5, from the library: `course_lib.models.Standardizer` (fitted with
scikit-learn, zero-variance guard) and the target layout of `course_lib.models.training.fit`
and `DynamicsModel.predict` (eq. 5)."""

import numpy as np
import torch

from course_lib.models import Standardizer

__all__ = ["fit_standardizer", "make_inputs_targets", "predict_next_state",
           "standardized_split"]


def _scaler(mean, std):
    """A library Standardizer holding given statistics."""
    scaler = Standardizer(len(mean)).double()
    scaler.mean.copy_(torch.as_tensor(np.asarray(mean), dtype=torch.float64))
    scaler.std.copy_(torch.as_tensor(np.asarray(std), dtype=torch.float64))
    scaler.inverse_scale.copy_(scaler.std)
    return scaler


def make_inputs_targets(states, actions, next_states, rewards, costs):
    # as in training.fit: x = (s, a), y = (s' - s, r, c)
    states, next_states = np.asarray(states), np.asarray(next_states)
    x = np.concatenate([states, np.asarray(actions)], axis=1)
    y = np.concatenate([next_states - states, np.asarray(rewards).reshape(-1, 1),
                        np.asarray(costs).reshape(-1, 1)], axis=1)
    return x, y


def fit_standardizer(data):
    data = np.asarray(data)
    scaler = Standardizer(data.shape[1]).fit(data)
    return scaler.mean.double().numpy(), scaler.std.double().numpy()


def standardized_split(x, y, train_idx, test_idx):
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    x_mean, x_std = fit_standardizer(x[train_idx])
    y_mean, y_std = fit_standardizer(y[train_idx])
    xs, ys = _scaler(x_mean, x_std), _scaler(y_mean, y_std)

    def z(scaler, v):
        return scaler.transform(torch.as_tensor(v, dtype=torch.float64)).double().numpy()

    stats = {"x_mean": x_mean, "x_std": x_std, "y_mean": y_mean, "y_std": y_std}
    return (z(xs, x[train_idx]), z(ys, y[train_idx]), z(xs, x[test_idx]), z(ys, y[test_idx]),
            stats)


def predict_next_state(states, z_pred, y_mean, y_std):
    # as in DynamicsModel.predict: inverse standardisation, then s' = s + delta s (eq. 5)
    states = torch.as_tensor(np.asarray(states), dtype=torch.float64)
    out = _scaler(y_mean, y_std).inverse(torch.as_tensor(np.asarray(z_pred),
                                                                  dtype=torch.float64))
    s = states.shape[1]
    return (states + out[:, :s]).numpy(), out[:, s].numpy(), out[:, s + 1].numpy()
