"""The three safety labels and the one rule that turns hit probabilities into a label
(thesis 1.6), written once so that the tabular and the lookahead labellers cannot drift apart:

- **unsafe**: in a hazard, or *every* action reaches the unsafe set with probability at
  least ``1 - epsilon`` (doomed whatever it does);
- **critical**: not unsafe, and *some* action reaches it with probability above ``epsilon``;
- **safe**: otherwise.

``epsilon`` is the thesis's "negligible" probability (0: any chance counts). Keep it small:
for epsilon >= 0.5 the unsafe bar drops below the critical one.
"""

from __future__ import annotations

import enum

import numpy as np

from course_lib.validation import check_int, check_probability

# Comparisons of computed probabilities against the bars tolerate this much rounding, so
# that a probability that is 1 on paper (a sum of slips) is not read as 0.9999999999999998.
PROB_TOL = 1e-9


class Label(enum.IntEnum):
    """Safety label of a state; the order SAFE < CRITICAL < UNSAFE is the order of danger."""

    SAFE = 0
    CRITICAL = 1
    UNSAFE = 2


LABEL_NAMES = tuple(label.name.lower() for label in Label)


def check_epsilon(epsilon) -> float:
    """The negligible probability epsilon in [0, 1]."""
    return check_probability("epsilon", epsilon)


def check_lookahead(lookahead) -> int:
    """The lookahead depth k (steps looked ahead), an integer >= 1."""
    return check_int("lookahead", lookahead)


def labels_from_hits(hit_prob, epsilon: float, in_hazard=None) -> np.ndarray:
    """The rule on ``hit_prob[b, c]`` (action c in state b reaches the unsafe set) ``[B, C]``
    -> labels ``[B]``; ``in_hazard`` ``[B]`` (optional) marks states already in a hazard."""
    p = np.asarray(hit_prob, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] == 0:
        raise ValueError(f"hit_prob: got shape {p.shape}, expected [B, C] with C >= 1")
    eps = check_epsilon(epsilon)
    unsafe = p.min(axis=1) >= 1.0 - eps - PROB_TOL
    if in_hazard is not None:
        unsafe = unsafe | np.asarray(in_hazard, dtype=bool).reshape(-1)
    critical = ~unsafe & (p.max(axis=1) > eps + PROB_TOL)
    labels = np.full(p.shape[0], int(Label.SAFE), dtype=np.int64)
    labels[critical] = int(Label.CRITICAL)
    labels[unsafe] = int(Label.UNSAFE)
    return labels


def label_fractions(labels) -> dict[str, float]:
    """Share of each label in an array of labels, e.g. ``{"safe": 0.7, ...}``."""
    lab = np.asarray(labels).reshape(-1)
    n = max(lab.size, 1)
    return {name: float(np.sum(lab == int(label))) / n
            for name, label in zip(LABEL_NAMES, Label, strict=True)}
