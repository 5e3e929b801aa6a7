"""Checkpoints: one file with weights, scaler statistics and config (atomic, safe load)."""

import json

import numpy as np
import pytest
import torch

from course_lib.models import CheckpointError, DynamicsModel, ModelConfig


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
    with pytest.raises(CheckpointError, match=r"other\.pt.*not a"):
        DynamicsModel.load(other)
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(ValueError, match="notes.txt"):
        DynamicsModel.load(text)
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        DynamicsModel.load(tmp_path / "missing.pt")
