"""Autograding of the exercises with pytest (see exercises/README.md).

``pytest exercises/NN_topic`` grades the student's file in that folder;
``--submission PATH`` grades another file; ``--submission reference`` grades the library's own
implementation. Points come from ``@pytest.mark.points(n)``; every test has a timeout; a
Gradescope-style results JSON and a table of points are written at the end.

From a notebook: ``course_lib.grading.grade("02_random_shooting")`` runs the same in a
subprocess (so a student's infinite loop cannot hang the kernel) and returns the results.
"""

from course_lib.grading.runner import EXERCISES_DIR, grade

__all__ = ["EXERCISES_DIR", "grade"]
