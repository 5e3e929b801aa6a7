"""The base of the CMDP env wrappers (the 6-tuple step of `course_lib.cmdp.base`)."""

from __future__ import annotations


class PassThrough:
    """Base of the CMDP wrappers: ``close`` and every public attribute the wrapper does
    not set itself go to the inner env (``self.env``)."""

    env = None  # set by the subclass

    def close(self) -> None:
        self.env.close()

    def __getattr__(self, name):
        if name.startswith("_") or name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)
