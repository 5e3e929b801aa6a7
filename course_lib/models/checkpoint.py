"""One-file checkpoints of a model: weights, standardisation statistics and config.

Files are written atomically (a temporary file in the same folder, then ``os.replace``),
so a crash mid-write never leaves a half-written checkpoint under the real name, and read
with ``torch.load(weights_only=True)``, which refuses to run code from a file.
"""

from __future__ import annotations

import os
import tempfile

import torch

CHECKPOINT_FORMAT = "course_lib.models.DynamicsModel"
CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A file that is not a readable course_lib model checkpoint (names the file)."""


def save_checkpoint(path, payload: dict) -> None:
    """Write ``payload`` (tensors, numbers, strings, lists, dicts) to ``path`` atomically."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    payload = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **payload}
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".pt")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def load_checkpoint(path, map_location="cpu") -> dict:
    """Read a checkpoint written by `save_checkpoint`.

    Raises FileNotFoundError for a missing file and `CheckpointError` (a ValueError) naming
    the file for a truncated, corrupt or foreign one.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"checkpoint {path!r} does not exist")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as err:
        raise CheckpointError(f"checkpoint {path!r} could not be read: it is truncated, corrupt "
                              f"or not a torch file ({type(err).__name__}: {err})") from err
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"checkpoint {path!r} is not a {CHECKPOINT_FORMAT} checkpoint "
                              "(written by DynamicsModel.save)")
    if payload.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"checkpoint {path!r} has version {payload.get('version')!r}, "
                              f"expected {CHECKPOINT_VERSION}")
    return payload
