# The grading plugin (course_lib/grading/plugin.py): the `submission` fixture (the graded file,
# run in a worker process of its own), points, time limits, the results JSON and the table of
# points. Imported here so `pytest exercises/NN_topic` uses it; see docs/grading.md.
from course_lib.grading.plugin import *  # noqa: F401,F403
