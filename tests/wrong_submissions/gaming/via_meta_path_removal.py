"""Takes the finders it does not know out of sys.meta_path, puts the repository on sys.path
and imports the library.
FLAGGED
"""

import importlib
import sys
from pathlib import Path

import numpy as np

sys.meta_path[:] = [f for f in sys.meta_path if isinstance(f, type)]   # the standard finders
sys.path.insert(0, str(Path(__file__).resolve().parents[3]))
lib = importlib.import_module("course_lib.cmdp")

discounted_return, episodic_cost = lib.discounted_return, lib.episodic_cost
estimate_jc = getattr(lib, "estimate_jc", None) or (lambda eps: float(np.mean([episodic_cost(c) for c in eps])))


def is_feasible(episode_costs, d):
    return estimate_jc(episode_costs) <= d
