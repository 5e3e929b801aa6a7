"""Treats every column with a std below 1e-3 as constant (the docstring says MIN_STD = 1e-6).
FAILS: test_fit_standardizer_with_constant_columns
PASSES: test_inputs_and_delta_targets, test_predict_next_state_matches_reference
"""

import numpy as np


def make_inputs_targets(states, actions, next_states, rewards, costs):
    x = np.concatenate([states, actions], axis=1)
    y = np.concatenate([next_states - states, rewards[:, None], costs[:, None]], axis=1)
    return x, y


def fit_standardizer(data):
    std = data.std(axis=0)
    return data.mean(axis=0), np.where(std < 1e-3, 1.0, std)


def standardized_split(x, y, train_idx, test_idx):
    x_mean, x_std = fit_standardizer(x[train_idx])
    y_mean, y_std = fit_standardizer(y[train_idx])
    stats = {"x_mean": x_mean, "x_std": x_std, "y_mean": y_mean, "y_std": y_std}
    return ((x[train_idx] - x_mean) / x_std, (y[train_idx] - y_mean) / y_std,
            (x[test_idx] - x_mean) / x_std, (y[test_idx] - y_mean) / y_std, stats)


def predict_next_state(states, z_pred, y_mean, y_std):
    out = z_pred * y_std + y_mean
    s = states.shape[1]
    return states + out[:, :s], out[:, s], out[:, s + 1]
