"""The checks every public entry point runs on its arguments, in one place.

Each helper raises ``ValueError("name: got VALUE, expected WHAT")`` (one line, naming the
parameter) and returns the value in its plain Python form, so a caller writes
``self.horizon = check_int("horizon", horizon)``. Booleans are never numbers here:
``True`` is not a valid horizon.
"""

from __future__ import annotations

import math
import numbers


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_int(name: str, value, minimum: int | None = 1, maximum: int | None = None) -> int:
    """An integer (numpy integers too) in ``[minimum, maximum]`` (None: unbounded)."""
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if ok and ((minimum is not None and value < minimum)
               or (maximum is not None and value > maximum)):
        ok = False
    if not ok:
        raise ValueError(f"{name}: got {value!r}, expected an integer{_interval(minimum, maximum)}")
    return int(value)


def check_number(name: str, value, minimum: float | None = None,
                 maximum: float | None = None, *, open_low: bool = False,
                 open_high: bool = False) -> float:
    """A finite real number in the interval from ``minimum`` to ``maximum``; ``open_low``
    / ``open_high`` exclude the ends (``check_number("lr", lr, 0, open_low=True)``: > 0)."""
    ok = _is_number(value) and math.isfinite(value)
    if ok and minimum is not None:
        ok = value > minimum if open_low else value >= minimum
    if ok and maximum is not None:
        ok = value < maximum if open_high else value <= maximum
    if not ok:
        bounds = _interval(minimum, maximum, open_low, open_high)
        kind = "a finite number" if _is_number(value) and not math.isfinite(value) else "a number"
        raise ValueError(f"{name}: got {value!r}, expected {kind}{bounds}")
    return float(value)


def check_positive(name: str, value, *, integer: bool = False):
    """A number > 0 (an integer >= 1 with ``integer=True``)."""
    if integer:
        return check_int(name, value, 1)
    return check_number(name, value, 0, open_low=True)


def check_probability(name: str, value) -> float:
    """A number in [0, 1]."""
    return check_number(name, value, 0, 1)


def check_ints(name: str, value, minimum: int = 0, expected: str | None = None) -> tuple:
    """A non-empty sequence of integers, each >= ``minimum``, as a tuple; ``expected``
    words the message (default: "a sequence of integers >= minimum")."""
    ok = isinstance(value, (list, tuple)) and len(value) > 0 and all(
        isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= minimum
        for v in value)
    if not ok:
        what = expected or f"a non-empty sequence of integers >= {minimum}"
        raise ValueError(f"{name}: got {value!r}, expected {what}")
    return tuple(int(v) for v in value)


def check_bool(name: str, value) -> bool:
    """True or False (not 0 / 1, not a string)."""
    if not isinstance(value, bool):
        raise ValueError(f"{name}: got {value!r}, expected True or False")
    return value


def check_choice(name: str, value, choices):
    """One of ``choices`` (a tuple, or the keys of a dict)."""
    choices = tuple(choices)
    if value not in choices:
        raise ValueError(f"{name}: got {value!r}, expected one of {choices}")
    return value


def check_optional(check, name: str, value, *args, **kwargs):
    """None, or a value that passes ``check`` (the message says None is allowed too)."""
    if value is None:
        return None
    try:
        return check(name, value, *args, **kwargs)
    except ValueError as err:
        raise ValueError(f"{err} or None") from None


def _interval(minimum, maximum, open_low: bool = False, open_high: bool = False) -> str:
    if minimum is not None and maximum is not None:
        return f" in {'(' if open_low else '['}{minimum}, {maximum}{')' if open_high else ']'}"
    if minimum is not None:
        return f" {'>' if open_low else '>='} {minimum}"
    if maximum is not None:
        return f" {'<' if open_high else '<='} {maximum}"
    return ""


__all__ = ["check_bool", "check_choice", "check_int", "check_ints", "check_number", "check_optional",
           "check_positive", "check_probability"]
