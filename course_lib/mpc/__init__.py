"""The MPC agent and the learning loop of the thesis (thesis 3.3-3.4, Algorithms 3 and 4).

::

    from course_lib.mpc import make_config, train, evaluate
    config = make_config("fast", env_id="course_lib/PointMass-v0", planner="cem")
    result = train(config, out="runs/pm-cem")        # writes the run folder, returns rows
    result.summary["ep_return_mean"], result.summary["ep_cost_mean"]
    train(out="runs/pm-cem", resume=True)            # after Ctrl-C or a kill: nothing lost
    evaluate("runs/pm-cem", episodes=10)

`MPCAgent` is the receding-horizon controller and `run_episode` drives any 6-tuple CMDP
env; the run folder's layout is in `course_lib.mpc.runfolder`, the figures in `plots`.
"""

from course_lib.mpc.agent import ActionRepeat, Episode, MPCAgent, RandomAgent, run_episode
from course_lib.mpc.config import PRESETS, LoopConfig, PlanConfig, RunConfig, make_config
from course_lib.mpc.loop import RunResult, evaluate, make_agent, summarize, train
from course_lib.mpc.runfolder import COLUMNS, RunFolder, read_progress

__all__ = ["COLUMNS", "PRESETS", "LoopConfig", "PlanConfig", "ActionRepeat", "Episode", "MPCAgent", "RandomAgent",
           "RunConfig", "RunFolder", "RunResult", "evaluate", "make_agent", "make_config",
           "read_progress", "run_episode", "summarize", "train"]
