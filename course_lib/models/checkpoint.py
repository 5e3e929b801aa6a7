"""One-file checkpoints of a model (weights, standardisation statistics, config), written
atomically (`atomic_write`) with a SHA-256 checksum beside them (``model.pt.sha256``, as
``sha256sum`` writes it), and read with ``torch.load(weights_only=True)``, which refuses to
run code from a file. A file whose bytes do not match its checksum is refused unread.
"""

from __future__ import annotations

import hashlib
import io
import os
import pickle
import tempfile
import warnings
from pathlib import Path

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
        Path(tmp).unlink(missing_ok=True)
        raise


def checksum_path(path) -> str:
    return os.fspath(path) + ".sha256"  # where the checkpoint's SHA-256 is kept


def save_checkpoint(path, payload: dict) -> None:
    """Write ``payload`` (tensors, numbers, strings, lists, dicts) to ``path`` atomically,
    its checksum first: a kill between the two leaves no checkpoint (a resume fits again)."""
    buf = io.BytesIO()
    torch.save({"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, **payload}, buf)
    line = f"{hashlib.sha256(buf.getvalue()).hexdigest()}  {os.path.basename(path)}\n"
    atomic_write(checksum_path(path), lambda f: f.write(line.encode()))
    atomic_write(path, lambda f: f.write(buf.getvalue()))


def verified_bytes(path) -> bytes:
    """The checkpoint's bytes, once they match its checksum (`CheckpointError` if not; a file
    saved before checksums were kept is read with a warning)."""
    path, side = os.fspath(path), checksum_path(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"checkpoint {path!r} does not exist")
    data = Path(path).read_bytes()
    if not os.path.exists(side):
        warnings.warn(f"checkpoint {path!r} has no checksum beside it; read unchecked",
                      stacklevel=3)
    elif hashlib.sha256(data).hexdigest() != Path(side).read_bytes()[:64].decode("latin-1"):
        raise CheckpointError(f"checkpoint {path!r}: its bytes do not match the SHA-256 "
                              f"checksum in {side}, so it was changed or damaged after it was "
                              "saved; refused (fit it again, or restore the file)")
    return data


def load_checkpoint(path, map_location="cpu") -> dict:
    """Read a checkpoint written by `save_checkpoint` (see `verified_bytes`): `CheckpointError`
    (a ValueError) naming the file for a truncated, corrupt, foreign or unsafe one."""
    data, path = verified_bytes(path), os.fspath(path)
    try:
        payload = torch.load(io.BytesIO(data), map_location=map_location, weights_only=True)
    except Exception as err:  # one line, without torch's advice to load unsafely
        why = " ".join(p.strip() for p in str(err).split("\n\n") if "weights_only" not in p
                       and "documentation" not in p).replace("\n", " ")[:200]
        unsafe = isinstance(err, pickle.UnpicklingError) and "GLOBAL" in why
        raise CheckpointError(f"checkpoint {path!r} " + (
            "refused: it holds Python objects that are not weights, and loading those could "
            "run code; course_lib loads only tensors and plain values" if unsafe else
            "could not be read: it is truncated, corrupt or not a torch file") +
            f" ({type(err).__name__}: {why})") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"checkpoint {path!r} is not a {CHECKPOINT_FORMAT} checkpoint "
                              "(written by DynamicsModel.save)")
    if payload.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"checkpoint {path!r} has version {payload.get('version')!r}, "
                              f"expected {CHECKPOINT_VERSION}")
    return payload
