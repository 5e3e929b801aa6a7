"""Sub-commands of `python -m course_lib` (see course_lib.cli)."""
