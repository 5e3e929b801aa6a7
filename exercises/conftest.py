# The grading plugin (course_lib/grading/plugin.py): the `submission` fixture, points, timeouts,
# the results JSON and the table of points. Imported here so `pytest exercises/NN_topic` uses it.
from course_lib.grading.plugin import *  # noqa: F401,F403
