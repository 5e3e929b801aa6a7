"""The argument checks of `course_lib.validation`: what each accepts, what it rejects, and
the one-line "name: got X, expected Y" message."""

from __future__ import annotations

import math

import numpy as np
import pytest

from course_lib.validation import (
    check_bool,
    check_choice,
    check_int,
    check_ints,
    check_number,
    check_optional,
    check_positive,
    check_probability,
)


def test_accepted_values_come_back_in_plain_python_form():
    assert check_int("n", 3) == 3
    assert type(check_int("n", np.int64(3))) is int
    assert check_int("seed", 0, minimum=0) == 0
    assert check_int("port", 65535, 1, 65535) == 65535
    assert check_number("x", -2) == -2.0 and type(check_number("x", np.float32(0.5))) is float
    assert check_number("gamma", 0.0, 0, 1, open_high=True) == 0.0
    assert check_positive("lr", 1e-4) == 1e-4
    assert check_positive("k", 2, integer=True) == 2
    assert check_probability("p", 1) == 1.0
    assert check_bool("flag", False) is False
    assert check_choice("mode", "ci", ("interactive", "ci")) == "ci"
    assert check_choice("level", 1, {0: "a", 1: "b"}) == 1
    assert check_optional(check_int, "max_steps", None) is None
    assert check_optional(check_int, "max_steps", 5) == 5


@pytest.mark.parametrize("check, args", [
    (check_int, ()), (check_int, (0,)), (check_number, ()), (check_number, (0, 1)),
    (check_positive, ()), (check_probability, ()),
])
@pytest.mark.parametrize("value", [True, False, np.bool_(True)])
def test_booleans_are_never_numbers(check, args, value):
    with pytest.raises(ValueError, match="flag: got"):
        check("flag", value, *args)


@pytest.mark.parametrize("call, message", [
    (lambda: check_int("horizon", 0), r"^horizon: got 0, expected an integer >= 1$"),
    (lambda: check_int("horizon", 2.0), r"^horizon: got 2\.0, expected an integer >= 1$"),
    (lambda: check_int("port", 70000, 1, 65535),
     r"^port: got 70000, expected an integer in \[1, 65535\]$"),
    (lambda: check_number("x", "a"), r"^x: got 'a', expected a number$"),
    (lambda: check_number("atol", -1, 0), r"^atol: got -1, expected a number >= 0$"),
    (lambda: check_number("gamma", 1.0, 0, 1, open_high=True),
     r"^gamma: got 1\.0, expected a number in \[0, 1\)$"),
    (lambda: check_number("d", math.inf), r"^d: got inf, expected a finite number$"),
    (lambda: check_number("d", math.nan, 0), r"^d: got nan, expected a finite number >= 0$"),
    (lambda: check_positive("lr", 0), r"^lr: got 0, expected a number > 0$"),
    (lambda: check_probability("p", 1.5), r"^p: got 1\.5, expected a number in \[0, 1\]$"),
    (lambda: check_bool("flag", 1), r"^flag: got 1, expected True or False$"),
    (lambda: check_choice("mode", "fast", ("ci", "grade")),
     r"^mode: got 'fast', expected one of \('ci', 'grade'\)$"),
    (lambda: check_optional(check_int, "max_steps", 0),
     r"^max_steps: got 0, expected an integer >= 1 or None$"),
    (lambda: check_ints("sizes", (64, True), 1),
     r"^sizes: got \(64, True\), expected a non-empty sequence of integers >= 1$"),
    (lambda: check_ints("sizes", (), 1), r"^sizes: got \(\), expected a non-empty"),
    (lambda: check_ints("sizes", 64, 1, "a tuple of widths"),
     r"^sizes: got 64, expected a tuple of widths$"),
])
def test_rejections_name_the_parameter_the_value_and_what_was_expected(call, message):
    with pytest.raises(ValueError, match=message) as err:
        call()
    assert "\n" not in str(err.value)


def test_a_sequence_of_integers_comes_back_as_a_tuple():
    assert check_ints("sizes", [64, np.int64(32)], 1) == (64, 32)
