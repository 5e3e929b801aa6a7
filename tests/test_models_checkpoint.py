"""Checkpoints: one file with weights, scaler statistics and config (atomic, safe load)."""

import hashlib
import json
import os

import numpy as np
import pytest
import torch

from course_lib.models import CheckpointError, DynamicsModel, ModelConfig
from course_lib.models.checkpoint import CHECKPOINT_FORMAT


def _trained(**cfg):
    rng = np.random.default_rng(0)
    s = rng.normal(size=(200, 5)) * [1, 10, 0.1, 3, 0]  # one constant column
    a = rng.uniform(-1, 1, size=(200, 2))
    model = DynamicsModel(5, 2, ModelConfig(hidden_sizes=(16, 16), epochs=2, **cfg))
    model.fit((s, a, s + 0.1 * a[:, :1], s[:, 0], (s[:, 0] > 1) * 1.0), progress=False)
    return model


@pytest.mark.parametrize("cfg", [{}, {"ensemble_size": 3, "cost_head": "classifier"}])
def test_reload_predicts_bit_for_bit(tmp_path, cfg):
    model = _trained(**cfg)
    path = tmp_path / "sub" / "model.pt"
    model.save(path)
    back = DynamicsModel.load(path)
    assert back.config == model.config and back.n_fits == model.n_fits
    s, a = torch.randn(64, 5), torch.rand(64, 2)
    for x, y in zip(model.predict(s, a), back.predict(s, a), strict=True):
        assert torch.equal(x, y)
    assert not any(p.name.startswith(".tmp") for p in path.parent.iterdir())  # no temp left
    json.dumps(model.config.to_dict())  # the config is JSON-ready for run folders


def test_truncated_file_names_the_file(tmp_path):
    path = tmp_path / "model.pt"
    _trained().save(path)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match="model.pt"):
        DynamicsModel.load(path)


def test_foreign_files_name_the_file(tmp_path):
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.warns(UserWarning), pytest.raises(CheckpointError, match=r"other\.pt.*not a"):
        DynamicsModel.load(other)
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.warns(UserWarning), pytest.raises(ValueError, match="notes.txt"):
        DynamicsModel.load(text)
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        DynamicsModel.load(tmp_path / "missing.pt")


def test_a_checksum_beside_the_file_refuses_changed_bytes(tmp_path):
    path = tmp_path / "model.pt"
    model = _trained()
    model.save(path)
    side = tmp_path / "model.pt.sha256"
    digest, name = side.read_text().split()
    assert name == "model.pt" and digest == hashlib.sha256(path.read_bytes()).hexdigest()
    raw = bytearray(path.read_bytes())
    mid = len(raw) // 2
    raw[mid:mid + 64] = bytes(b ^ 0xFF for b in raw[mid:mid + 64])
    path.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match=r"model\.pt.*do not match the SHA-256"):
        DynamicsModel.load(path)
    model.save(path)  # saved again: file and checksum agree
    DynamicsModel.load(path)
    side.unlink()     # a file saved without one (by an older version): read, with a warning
    with pytest.warns(UserWarning, match="no checksum"):
        DynamicsModel.load(path)


def test_unsafe_content_is_refused_as_such_and_random_bytes_as_unreadable(tmp_path):
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    evil, noise = tmp_path / "evil.pt", tmp_path / "noise.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "model": Payload()}, evil)
    noise.write_bytes(np.random.default_rng(0).bytes(4000))
    with pytest.warns(UserWarning), pytest.raises(CheckpointError) as refused:
        DynamicsModel.load(evil)
    message = str(refused.value).replace(str(tmp_path), "")
    assert "refused" in message and "could run code" in message and "corrupt" not in message
    assert not marker.exists()
    with pytest.warns(UserWarning), pytest.raises(CheckpointError) as unreadable:
        DynamicsModel.load(noise)
    message = str(unreadable.value).replace(str(tmp_path), "")
    assert "corrupt" in message and "refused" not in message
    for err in (refused.value, unreadable.value):
        assert "weights_only" not in str(err) and "\n" not in str(err)
