"""Autograding of the exercises with pytest (see exercises/README.md and docs/grading.md).

``pytest exercises/NN_topic`` grades the student's file in that folder; ``--submission PATH``
grades another file; ``--submission reference`` grades the folder's reference.py (a plain
implementation, held against the library by tests/test_exercise_references.py). The
submission runs in a worker process of its own (remote.py, worker.py, wire.py); the tests,
the points and the Gradescope-style results JSON stay in pytest's process. From a notebook,
``grade("02_random_shooting")`` runs the same in a subprocess.
"""

from course_lib.grading.remote import fetch, put
from course_lib.grading.runner import EXERCISES_DIR, grade

__all__ = ["EXERCISES_DIR", "fetch", "grade", "put"]
