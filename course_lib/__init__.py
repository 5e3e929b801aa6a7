"""course_lib: safe model-based RL, "Model Predictive Control with a Learned Model for Safe
Exploration", as a course. Quick tour::

    import course_lib
    env = course_lib.make("course_lib/SafeCarGoal1-v0")   # CMDP: 6-tuple step
    obs, info = env.reset(seed=0)
    obs, reward, cost, terminated, truncated, info = env.step(env.action_space.sample())

``gymnasium.make("course_lib/SafeCarGoal1-v0")`` gives the plain Gymnasium 5-tuple with
``info["cost"]`` (importing course_lib registers the ids).
"""

from course_lib.envs.registration import ENV_IDS, make, register_envs

__version__ = "0.1.0"
__all__ = ["ENV_IDS", "make", "register_envs", "__version__"]

register_envs()
