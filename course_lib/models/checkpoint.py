"""One-file checkpoints of a model (weights, standardisation statistics, config), written
atomically (`atomic_write`) and read with ``torch.load(weights_only=True)``, which refuses to
run code from a file.
"""

from __future__ import annotations

import os
import tempfile

import torch

CHECKPOINT_FORMAT = "course_lib.models.DynamicsModel"
CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A file that is not a readable course_lib model checkpoint (names the file)."""


def atomic_write(path, write) -> None:
    """Call ``write(f)`` on a temporary file in ``path``'s folder (created if missing), sync
    it to disk, then rename it to ``path``; on any error the temporary file is removed."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def save_checkpoint(path, payload: dict) -> None:
    """Write ``payload`` (tensors, numbers, strings, lists, dicts) to ``path`` atomically."""
    payload = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **payload}
    atomic_write(path, lambda f: torch.save(payload, f))


def load_checkpoint(path, map_location="cpu") -> dict:
    """Read a checkpoint written by `save_checkpoint`: FileNotFoundError for a missing file,
    `CheckpointError` (a ValueError) naming the file for a truncated, corrupt or foreign one."""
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
