"""Safe, critical and unsafe states, and safe exploration (thesis 1.6).

- `labels`: the `Label` values and the one rule every labeller ends in.
- `tabular`: exact labels of a tabular CMDP from P (`grid_labels`, `tabular_labels`).
- `continuous`: labels by holding candidate actions for a lookahead of k steps, from the
  true simulator (`SimulatorSource`) or a learned model (`ModelSource`).
- `label_map`: the Fig. 4 analogue over a grid of positions, and the confusion matrix.
- `shield`: shielded random exploration for collecting data (`Shield`, `explore`).
"""

from course_lib.safety.continuous import (
    LabelResult,
    Lookahead,
    ModelSource,
    SimulatorSource,
    check_candidates,
    grid_candidates,
    label_state,
    label_states,
    sampled_candidates,
)
from course_lib.safety.hazard_tests import (
    env_hazard_test,
    lidar_hazard_test,
    point_mass_hazard_test,
)
from course_lib.safety.label_map import (
    LabelMap,
    confusion_matrix,
    label_map,
    place_state,
    plot_confusion,
    plot_label_map,
    plot_label_maps,
)
from course_lib.safety.labels import (
    LABEL_NAMES,
    Label,
    check_epsilon,
    check_lookahead,
    label_fractions,
    labels_from_hits,
)
from course_lib.safety.shield import (
    ExplorationLog,
    Shield,
    ShieldedAgent,
    ShieldStats,
    coverage,
    explore,
)
from course_lib.safety.tabular import (
    TabularLabels,
    grid_labels,
    reach_probabilities,
    tabular_labels,
    unsafe_set,
)

__all__ = [
    "LABEL_NAMES", "ExplorationLog", "Label", "LabelMap", "LabelResult", "Lookahead",
    "ModelSource", "Shield", "ShieldStats", "ShieldedAgent", "SimulatorSource",
    "TabularLabels", "check_candidates", "check_epsilon", "check_lookahead",
    "confusion_matrix", "coverage", "env_hazard_test", "explore", "grid_candidates",
    "grid_labels", "label_fractions", "label_map", "label_state", "label_states",
    "labels_from_hits", "lidar_hazard_test", "place_state", "plot_confusion", "plot_label_map",
    "plot_label_maps", "point_mass_hazard_test", "reach_probabilities", "sampled_candidates",
    "tabular_labels", "unsafe_set",
]
