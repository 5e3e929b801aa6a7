"""The wire between the grader and the worker process that runs a submission.

Messages are pickles with an 8-byte length in front. Each side keeps a table of the live
objects the other side may use: what is not plain data (a test's model, an env, a student's
class or network) stays where it lives and crosses as a reference, so a call on it goes back
over the wire. Tensors cross as numpy arrays. The grader reads what the worker sends with a
restricted unpickler that builds only numpy arrays, numbers, strings and containers: a
submission cannot make the grader run code by what it returns. No import of course_lib here:
the worker loads this file by its path, without the library.
"""

from __future__ import annotations

import io
import os
import pickle
import types

MAX_MESSAGE = 256 * 2**20   # bytes; a bigger message ends the worker
PLAIN = (type(None), bool, int, float, complex, str, bytes, bytearray, range, slice,
         list, tuple, dict, set, frozenset, pickle.PickleBuffer)
# The only globals a message from the worker may name (numpy's array and scalar builders).
ALLOWED_GLOBALS = {(m, n) for m in ("numpy._core.multiarray", "numpy.core.multiarray")
                   for n in ("_reconstruct", "scalar")} | {
    ("numpy", "ndarray"), ("numpy", "dtype"), ("numpy._core.numeric", "_frombuffer"),
    ("numpy.core.numeric", "_frombuffer"), ("collections", "OrderedDict"),
    ("builtins", "complex"), ("builtins", "set"), ("builtins", "frozenset"),
    ("builtins", "slice"), ("builtins", "range"), ("builtins", "bytearray")}
# Roots of the modules whose objects the grader sends as data (the worker can rebuild them).
DATA_ROOTS = ("builtins", "numpy", "torch", "collections", "copyreg", "_codecs")
TENSOR_DTYPES = ("float16", "bfloat16", "float32", "float64", "int8", "int16", "int32",
                 "int64", "uint8", "bool", "complex64", "complex128")


class Table:
    """Live objects the other side refers to by number."""

    def __init__(self):
        self.objects: dict[int, object] = {}
        self.next_id = 1

    def add(self, obj) -> int:
        self.next_id += 1
        self.objects[self.next_id] = obj
        return self.next_id

    def get(self, oid):
        if oid not in self.objects:
            raise LookupError(f"no live object number {oid} (it belonged to an earlier test or "
                              "an earlier worker)")
        return self.objects[oid]


def frame(payload: bytes) -> bytes:
    return len(payload).to_bytes(8, "little") + payload


def write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def read_exact(fd: int, n: int) -> bytes:
    """Blocking read of n bytes (the worker's side); b'' means the other side is gone."""
    parts, left = [], n
    while left:
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            return b""
        parts.append(chunk)
        left -= len(chunk)
    return b"".join(parts)


def is_grader_data(obj) -> bool:
    """Whether the grader sends ``obj`` by value: plain values and numpy / torch objects
    (networks, optimizers, generators). Functions, test classes, envs go by reference."""
    if type(obj) in PLAIN:
        return True
    if isinstance(obj, types.MethodType):
        return False
    if isinstance(obj, type) or callable(obj) and hasattr(obj, "__qualname__"):
        return str(getattr(obj, "__module__", None)).split(".")[0] in DATA_ROOTS
    module = type(obj).__module__ or ""
    return module.split(".")[0] in DATA_ROOTS or module.startswith("gymnasium.spaces")


def is_worker_data(obj) -> bool:
    """Whether the worker sends ``obj`` by value: only what the grader's restricted
    unpickler rebuilds (plain values, numpy arrays of numbers, numpy scalars and dtypes)."""
    import numpy as np  # the worker has numpy; imported here so the grader's side stays light
    t = type(obj)
    if t in PLAIN or t.__name__ == "OrderedDict" and t.__module__ == "collections":
        return True
    if t is np.ndarray:
        return not obj.dtype.hasobject
    if isinstance(obj, np.generic) or t.__module__ == "numpy.dtypes" or t is np.dtype:
        return not isinstance(obj, np.object_)
    return (getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)) \
        in ALLOWED_GLOBALS


def tensor_to_wire(t):
    """A torch tensor as ("t", array, dtype, requires_grad) for the restricted unpickler."""
    data = t.detach().cpu()
    dtype = str(data.dtype).removeprefix("torch.")
    if dtype == "bfloat16":
        data = data.float()
    return ("t", data.numpy().copy(), dtype, bool(t.requires_grad))


def tensor_from_wire(array, dtype, requires_grad):
    import numpy as np
    import torch
    if dtype not in TENSOR_DTYPES or type(array) is not np.ndarray:
        raise pickle.UnpicklingError(f"a tensor of dtype {dtype!r} cannot cross")
    out = torch.from_numpy(np.array(array)).to(getattr(torch, dtype))
    return out.requires_grad_(True) if requires_grad and out.is_floating_point() else out


class SafeUnpickler(pickle.Unpickler):
    """Rebuilds only ALLOWED_GLOBALS; references come back through ``resolve(pid)``."""

    def __init__(self, data: bytes, resolve):
        super().__init__(io.BytesIO(data))
        self._resolve = resolve

    def find_class(self, module, name):
        if (module, name) not in ALLOWED_GLOBALS:
            raise pickle.UnpicklingError(
                f"the submission sent an object of type {module}.{name}, which cannot cross "
                "to the grader (return numbers, numpy arrays, tensors or containers of them)")
        return super().find_class(module, name)

    def persistent_load(self, pid):
        return self._resolve(pid)


class RefPickler(pickle.Pickler):
    """Pickles data by value and everything else through ``ref(obj)`` (or None for data)."""

    def __init__(self, file, ref):
        super().__init__(file, protocol=5)
        self._ref = ref

    def persistent_id(self, obj):
        return self._ref(obj)


def dumps(obj, ref) -> bytes:
    buf = io.BytesIO()
    RefPickler(buf, ref).dump(obj)
    return buf.getvalue()
