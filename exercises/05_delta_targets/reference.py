"""Reference for exercise 5: delta-state targets and their standardisation (thesis 2.1 eq. 5,
2.5.1, 3.3), in plain numpy.

The network is trained on inputs (s, a) and targets (s' - s, r, c), so that
s' = s + f_theta(s, a). Both sides are standardised per column with the mean and the
population standard deviation of the training rows only (a constant column keeps std 1);
a prediction goes back to raw units by undoing that and adding s.
`tests/test_exercise_references.py` holds these functions against
`course_lib.models.Standardizer` and `course_lib.models.DynamicsModel`.
"""

import numpy as np

__all__ = ["fit_standardizer", "make_inputs_targets", "predict_next_state",
           "standardized_split"]

MIN_STD = 1e-6  # below this a column counts as constant


def _column(name, values, n):
    """A per-transition number ([N]) as a column [N, 1], checked."""
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (n,):
        raise ValueError(f"{name}: got shape {v.shape}, expected ({n},), one per transition")
    return v[:, None]


def make_inputs_targets(states, actions, next_states, rewards, costs):
    """x = (s, a) [N, S + A] and y = (s' - s, r, c) [N, S + 2]."""
    states, next_states = np.asarray(states, np.float64), np.asarray(next_states, np.float64)
    actions = np.asarray(actions, np.float64)
    if states.ndim != 2 or next_states.shape != states.shape or len(actions) != len(states):
        raise ValueError(f"states, actions, next_states: got shapes {states.shape}, "
                         f"{actions.shape}, {next_states.shape}, expected [N, S], [N, A], [N, S]")
    n = len(states)
    x = np.concatenate([states, actions], axis=1)
    y = np.concatenate([next_states - states, _column("rewards", rewards, n),
                        _column("costs", costs, n)], axis=1)
    return x, y


def fit_standardizer(data):
    """Per-column mean and population std [D]; constant columns get std 1.0."""
    data = np.asarray(data, dtype=np.float64)
    if data.ndim != 2 or len(data) == 0:
        raise ValueError(f"data: got shape {data.shape}, expected [N >= 1, D]")
    std = data.std(axis=0)                                  # ddof = 0
    return data.mean(axis=0), np.where(std < MIN_STD, 1.0, std)


def standardized_split(x, y, train_idx, test_idx):
    """(v - mean) / std of both parts, with the statistics of the training rows only."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    train_idx, test_idx = np.asarray(train_idx), np.asarray(test_idx)
    shared = np.intersect1d(train_idx, test_idx)
    if shared.size:
        raise ValueError(f"train_idx, test_idx: rows {shared[:5].tolist()} are in both, "
                         "expected disjoint parts")
    x_mean, x_std = fit_standardizer(x[train_idx])
    y_mean, y_std = fit_standardizer(y[train_idx])
    stats = {"x_mean": x_mean, "x_std": x_std, "y_mean": y_mean, "y_std": y_std}
    return ((x[train_idx] - x_mean) / x_std, (y[train_idx] - y_mean) / y_std,
            (x[test_idx] - x_mean) / x_std, (y[test_idx] - y_mean) / y_std, stats)


def predict_next_state(states, z_pred, y_mean, y_std):
    """Raw (s', r, c) from the standardised (delta s, r, c): undo, then s' = s + delta s."""
    states, z_pred = np.asarray(states, np.float64), np.asarray(z_pred, np.float64)
    s = states.shape[1]
    if z_pred.shape != (len(states), s + 2):
        raise ValueError(f"z_pred: got shape {z_pred.shape}, expected {(len(states), s + 2)} "
                         "= [N, S + 2]")
    out = z_pred * np.asarray(y_std) + np.asarray(y_mean)   # raw delta s, r, c
    return states + out[:, :s], out[:, s], out[:, s + 1]
