"""Autograding of the exercises with pytest (see exercises/README.md).

``pytest exercises/NN_topic`` grades the student's file in that folder; ``--submission PATH``
grades another file; ``--submission reference`` grades the folder's reference.py (a plain
implementation, held against the library by tests/test_exercise_references.py). Points come
from ``@pytest.mark.points(n)``; every test has a timeout; a Gradescope-style results JSON and
a table of points are written at the end. From a notebook, ``grade("02_random_shooting")``
runs the same in a subprocess (a student's infinite loop cannot hang the kernel).
"""

from course_lib.grading.runner import EXERCISES_DIR, grade

__all__ = ["EXERCISES_DIR", "grade"]
