"""The Goal1 study beside the teaching core: what it takes to make MPC over a learned model
work on the Safety-Gym-style Goal1 task, and the ``best`` preset it found.

It imports the core (`course_lib`) through its extension points and the core never
imports it: `StudyConfig` extends `course_lib.mpc.RunConfig` with a group of levers
(`StudyLevers`) and builds the run's parts from them; `StudyModel` extends the core's
`DynamicsModel`; `ICEM` extends its `CEM`; `LidarCost` and `LidarReward` are a planner's
cost and reward functions. Its command line is the core's over these::

    python -m course_lib_study train --env course_lib/SafeCarGoal1-v0 --preset best --out runs/best
    python -m course_lib_study fork runs/best --at 1 --out runs/best-h15 --horizon 15 --iterations 2
    python -m course_lib_study page            # rebuild docs/results.md from the committed runs

What each lever bought is in the study's section of docs/results.md.
"""

from course_lib_study.config import (
    ENV_REFINEMENTS,
    PRESETS,
    StudyConfig,
    StudyLevers,
    make_config,
)
from course_lib_study.model import StudyModel, StudyModelConfig

__all__ = ["ENV_REFINEMENTS", "PRESETS", "StudyConfig", "StudyLevers", "StudyModel",
           "StudyModelConfig", "make_config"]
