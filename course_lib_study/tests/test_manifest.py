"""The committed run data keeps its rule (docs/runs/README.md) and its manifest."""

from __future__ import annotations

import json
import shutil

from course_lib_study import manifest


def test_the_committed_data_keeps_the_rule_and_matches_its_manifest():
    assert manifest.rule_breaks() == []
    assert manifest.main(["--check"]) == 0
    listed = json.loads((manifest.ROOT / manifest.MANIFEST).read_text())
    assert listed["bytes"] <= manifest.MAX_BYTES


def test_the_check_fails_on_a_checkpoint_a_changed_file_or_a_stale_manifest(tmp_path, capsys):
    root = tmp_path / "runs"
    shutil.copytree(manifest.ROOT / "car_rs_s0", root / "car_rs_s0")
    assert manifest.main(["--root", str(root)]) == 0
    assert manifest.main(["--root", str(root), "--check"]) == 0
    (root / "car_rs_s0" / "progress.csv").write_text("changed\n")
    assert manifest.main(["--root", str(root), "--check"]) == 1
    assert "out of date" in capsys.readouterr().err
    (root / "car_rs_s0" / "checkpoints").mkdir()
    (root / "car_rs_s0" / "checkpoints" / "iter_001.pt").write_bytes(b"weights")
    assert manifest.main(["--root", str(root), "--check"]) == 1
    assert "checkpoints/iter_001.pt" in capsys.readouterr().err
