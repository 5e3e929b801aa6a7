"""Fits the standardisation on every row, test split included, before splitting.
FAILS: test_statistics_come_from_the_training_rows, test_standardized_arrays_match_reference
PASSES: test_inputs_and_delta_targets, test_predict_next_state_matches_reference
"""

import numpy as np

MIN_STD = 1e-6


def make_inputs_targets(states, actions, next_states, rewards, costs):
    x = np.concatenate([states, actions], axis=1)
    y = np.concatenate([next_states - states, rewards[:, None], costs[:, None]], axis=1)
    return x, y


def fit_standardizer(data):
    mean, std = data.mean(axis=0), data.std(axis=0)
    return mean, np.where(std < MIN_STD, 1.0, std)


def standardized_split(x, y, train_idx, test_idx):
    x_mean, x_std = fit_standardizer(x)
    y_mean, y_std = fit_standardizer(y)
    stats = {"x_mean": x_mean, "x_std": x_std, "y_mean": y_mean, "y_std": y_std}
    return ((x[train_idx] - x_mean) / x_std, (y[train_idx] - y_mean) / y_std,
            (x[test_idx] - x_mean) / x_std, (y[test_idx] - y_mean) / y_std, stats)


def predict_next_state(states, z_pred, y_mean, y_std):
    y = z_pred * y_std + y_mean
    s = states.shape[1]
    return states + y[:, :s], y[:, s], y[:, s + 1]

