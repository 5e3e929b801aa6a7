"""Exercise 5: delta-state targets and standardisation (thesis 2.1 eq. 5, 2.5.1, 3.3).

The network does not predict the next state s' itself but the change s' - s, together with
the reward r and the cost c: s' = s + f_theta(s, a) (eq. 5). Inputs and targets are
standardised column by column with statistics of the *training* part only.
Fill in the four functions; none of them may change the arrays it is given (standardise
into new arrays, not in place).

Run `pytest exercises/05_delta_targets` to grade this file.
"""

import numpy as np

MIN_STD = 1e-6  # a column whose standard deviation is below this counts as constant


def make_inputs_targets(states, actions, next_states, rewards, costs):
    """Training pairs from N transitions: inputs x = (s, a) and targets y = (s' - s, r, c).

    states, next_states: [N, S]; actions: [N, A]; rewards, costs: [N].
    Returns (x [N, S + A], y [N, S + 2]); the column order is exactly as written above.
    Hint (thesis 2.1, eq. 5): ``np.concatenate([...], axis=1)``; make r and c columns with
    ``rewards[:, None]``.
    """
    raise NotImplementedError("make_inputs_targets")


def fit_standardizer(data):
    """Per-column mean and standard deviation of ``data`` [N, D], each of shape [D].

    Zero-variance guard: where the (population) standard deviation is below MIN_STD, use 1.0
    instead, so that standardising a constant column gives 0 instead of inf or NaN (a lidar
    bin that never fires is such a column).
    """
    raise NotImplementedError("fit_standardizer")


def standardized_split(x, y, train_idx, test_idx):
    """Standardise inputs and targets with statistics fitted on the training rows only.

    x: [N, Din], y: [N, Dout]; train_idx, test_idx: integer row indices (disjoint).
    Returns (x_train, y_train, x_test, y_test, stats), the four arrays standardised as
    (v - mean) / std, and stats = {"x_mean", "x_std", "y_mean", "y_std"} (numpy arrays).
    Hint (thesis 3.3): the test rows play the part of data the model has never seen; their
    statistics must not leak into the training. Check ``x_train.mean(axis=0)`` is about 0.
    """
    raise NotImplementedError("standardized_split")


def predict_next_state(states, z_pred, y_mean, y_std):
    """Turn the network's standardised output back into raw predictions.

    states: [N, S], the s the prediction started from; z_pred: [N, S + 2], standardised
    (delta s, r, c); y_mean, y_std: [S + 2], the target statistics.
    Returns (next_states [N, S], rewards [N], costs [N]).
    Hint (eq. 5): undo the standardisation first, then s' = s + delta s.
    """
    raise NotImplementedError("predict_next_state")
