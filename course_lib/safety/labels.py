"""The three safety labels and the rule that turns hit probabilities into a label (thesis 1.6).

Every labeller of the package (the exact tabular one and the lookahead ones for continuous
envs) ends in the same rule, written once here so the two cannot drift apart:

- **unsafe**: the state is in a hazard, or *every* action reaches the unsafe set with
  probability at least ``1 - epsilon`` (the agent is doomed whatever it does);
- **critical**: not unsafe, and *some* action reaches it with probability above ``epsilon``
  (a non-negligible action leads to harm);
- **safe**: otherwise (no action is likely to lead to harm, though one may lead to a
  critical state).

``epsilon`` is the "negligible" probability of the thesis; 0 means any chance counts. Use a
small value (0 to 0.1): for epsilon >= 0.5 the unsafe bar ``1 - epsilon`` drops below the
critical bar and every state with a risky action becomes unsafe.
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
    """The negligible probability epsilon in [0, 1], else ValueError naming ``epsilon``."""
    return check_probability("epsilon", epsilon)


def check_lookahead(lookahead) -> int:
    """The lookahead depth k (steps looked ahead), an integer >= 1, else ValueError naming
    ``lookahead``."""
    return check_int("lookahead", lookahead)


def labels_from_hits(hit_prob, epsilon: float, in_hazard=None) -> np.ndarray:
    """Apply the unsafe / critical / safe rule to hit probabilities ``[B, C]`` -> labels ``[B]``.

    ``hit_prob[b, c]`` is the probability that action (or candidate) c taken in state b
    reaches the unsafe set; ``in_hazard`` ``[B]`` (optional) marks states already in a hazard.
    """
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
