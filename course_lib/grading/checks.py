"""Checks the graders use on what a submission does to the data it is given: a function
must leave its inputs as they were, and an object must keep copies of what it stores.
Both need the data on the submission's side of the process boundary: ``put`` leaves a copy
there, ``fetch`` reads it back, ``scribble`` changes it in place there."""

from __future__ import annotations

import numpy as np

from course_lib.grading.remote import RemoteObject, fetch, put


def same(a, b) -> bool:
    """Equal values (arrays: shape and entries, NaN equal to NaN; containers: item by item)."""
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and \
            all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if hasattr(a, "detach"):            # a tensor
        a, b = a.detach().numpy(), b.detach().numpy() if hasattr(b, "detach") else b
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")
    return a == b


def _keeps(value) -> bool:
    return isinstance(value, (np.ndarray, list, tuple, dict)) or hasattr(value, "detach")


def call_unchanged(fn: RemoteObject, *args, **kwargs):
    """``fn(*args, **kwargs)`` with its array (and list) arguments kept in the submission's
    process; fails if the call changed any of them there. Returns the call's result."""
    __tracebackhide__ = True
    names = [i for i, v in enumerate(args) if _keeps(v)] + [k for k, v in kwargs.items()
                                                             if _keeps(v)]
    values = [args[n] if isinstance(n, int) else kwargs[n] for n in names]
    refs = dict(zip(names, put(fn, *values), strict=True)) if values else {}
    result = fn(*[refs.get(i, v) for i, v in enumerate(args)],
                **{k: refs.get(k, v) for k, v in kwargs.items()})
    for name, original in zip(names, values, strict=True):
        what = f"argument {name + 1}" if isinstance(name, int) else f"argument {name!r}"
        assert same(original, fetch(refs[name])), (
            f"{fn._label} changed its {what} in place: leave the caller's data as it was "
            "(work on a copy)")
    return result


def call_kept(fn: RemoteObject, *args, **kwargs) -> RemoteObject:
    """Call ``fn`` and leave its result in the submission's process (to scribble on it)."""
    return fn._worker.request(("keep", fn._id, args, kwargs), f"{fn._label}()", fn)


def scribble(remote: RemoteObject) -> int:
    """Add 1000 in place to every array or tensor ``remote`` holds, in the submission's
    process; returns how many it changed."""
    return remote._worker.request(("scribble", remote._id), f"scribble({remote._label})", remote)


__all__ = ["call_kept", "call_unchanged", "fetch", "put", "same", "scribble"]
