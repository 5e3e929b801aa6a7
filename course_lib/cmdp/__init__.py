"""Constrained MDPs (thesis 1.1): the step contract and small teaching CMDPs."""

from course_lib.cmdp.base import CMDPEnv, GymnasiumAdapter, check_action

__all__ = ["CMDPEnv", "GymnasiumAdapter", "check_action"]
