"""Run folders and the command line under faults and bad input: a damaged file is named in
one line (exit 2, no traceback), a failing command changes no byte of the folder, and a
run that cannot start leaves no folder behind."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from course_lib.cli import main, plain
from course_lib.models import DynamicsModel
from course_lib.mpc import read_progress
from course_lib.mpc.runfolder import RunFileError

ROOT = Path(__file__).resolve().parents[1]
PM = "course_lib/PointMass-v0"
TINY = ["--env", PM, "--preset", "fast", "--iterations", "1", "--random-episodes", "2",
        "--eval-episodes", "1", "--max-episode-steps", "20", "--epochs", "1",
        "--hidden-sizes", "16,16", "--samples", "20", "--threads", "1", "--no-progress", "--quiet"]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """One finished tiny run; each test works on its own copy."""
    run = tmp_path_factory.mktemp("made") / "run"
    assert main(["train", *TINY, "--out", str(run)]) == 0
    return run


@pytest.fixture
def run(made, tmp_path):
    return Path(shutil.copytree(made, tmp_path / "run"))


def snapshot(folder: Path) -> dict:
    """Every file under ``folder`` and its bytes (what a failing command must not change)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def fails(args, capsys, *names) -> str:
    """Run the CLI, expect exit 2 with one line naming each of ``names``; return it."""
    code = main([str(a) for a in args])
    err = capsys.readouterr().err.strip()
    lines = [ln for ln in err.splitlines() if not ln.startswith("warning:")]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    assert "Traceback" not in err and "weights_only" not in err, err
    for name in names:
        assert name in lines[0], (name, lines[0])
    return lines[0]


def flip(path: Path, n: int = 64) -> None:
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid:mid + n] = bytes(b ^ 0xFF for b in data[mid:mid + n])
    path.write_bytes(bytes(data))


# ------------------------------------------------------------------ progress.csv, config.json
@pytest.mark.parametrize("damage, where", [
    (lambda t: t[: t.rstrip("\n").rfind("\n") + 10], "line 4"),           # truncated
    (lambda t: t + "1,2,three\n", "line 5"),                               # a garbage row
    (lambda t: t.replace("\n1,2,", "\n1,two,", 1), "line 3, column episode"),
    (lambda t: "", "line 1"),
])
def test_a_damaged_progress_csv_is_named_with_its_line(run, capsys, damage, where):
    csv = run / "progress.csv"
    csv.write_text(damage(csv.read_text()))
    with pytest.raises(RunFileError, match=where):
        read_progress(run)
    before = snapshot(run)
    fails(["compare", run, "--out", run.parent / "c.png"], capsys, "progress.csv", where)
    assert snapshot(run) == before and not (run.parent / "c.png").exists()


def test_resume_rebuilds_a_damaged_progress_csv_from_the_episodes_and_says_so(run, capsys):
    good = read_progress(run)
    (run / "progress.csv").write_text("iteration,episode\n1,")
    assert main(["train", "--resume", "--out", str(run), "--quiet", "--no-progress"]) == 0
    assert "warning:" in capsys.readouterr().err
    again = read_progress(run)
    assert [(r["phase"], r["ep_return"]) for r in again] == \
        [(r["phase"], r["ep_return"]) for r in good]


def test_a_run_with_no_rows_yet_has_the_header_its_rows_will_have(run):
    """A sweep killed just after a trial began leaves the header alone; the resumed run's
    progress.csv must begin with that same line."""
    from course_lib.mpc.runfolder import RunFolder

    header = (run / "progress.csv").read_text().splitlines()[0]
    RunFolder(run).write_progress([])
    assert (run / "progress.csv").read_text().splitlines() == [header]


@pytest.mark.parametrize("name", ["progress.csv", "config.json"])
def test_bytes_that_are_not_utf8_are_named(run, capsys, name):
    (run / name).write_bytes(os.urandom(16) + b"\xff\xfe")
    before = snapshot(run)
    for args in (["compare", run, "--out", run.parent / "c.png"],
                 ["train", "--resume", "--out", run, "--iterations", "3", "--quiet"],
                 ["evaluate", run, "--no-progress"]):
        if (args[0] == "compare") == (name == "progress.csv"):
            fails(args, capsys, name, "UTF-8")
    assert snapshot(run) == before


def test_a_failed_resume_leaves_every_byte_of_the_folder_as_it_was(made, run, capsys):
    flip(run / "episodes" / "iter_001" / "random_0001.npz")
    before = snapshot(run)
    fails(["train", "--resume", "--out", run, "--iterations", "3", "--quiet"], capsys,
          "random_0001.npz")
    assert snapshot(run) == before          # config.json's iterations and verbose as they were
    # ... and the same for a config.json cut short or not an object, and for bad curves
    for name, text, words in (("config.json", '{"horizon": [1]', "line 1"),
                              ("config.json", '["not", "an object"]', "expected an object"),
                              ("curves/fit_001.json", '{"train_loss": 3}', "train_loss")):
        shutil.rmtree(run)
        shutil.copytree(made, run)
        (run / name).write_text(text)
        before = snapshot(run)
        fails(["train", "--resume", "--out", run, "--iterations", "3", "--quiet"], capsys,
              name.split("/")[-1], words)
        assert snapshot(run) == before


# ------------------------------------------------------------------ checkpoints
def test_a_flipped_checkpoint_is_refused_by_its_checksum(run, capsys):
    flip(run / "checkpoints" / "iter_001.pt")
    before = snapshot(run)
    line = fails(["evaluate", run, "--no-progress"], capsys, "iter_001.pt", "checksum")
    assert "corrupt" not in line
    fails(["train", "--resume", "--out", run, "--iterations", "2", "--quiet"], capsys,
          "checksum")
    fails(["record", "--policy", run, "--out", run.parent / "r.html"], capsys, "checksum")
    assert snapshot(run) == before and not (run.parent / "r.html").exists()


def test_random_bytes_and_unsafe_pickles_are_told_apart(run, capsys, tmp_path):
    ckpt = run / "checkpoints" / "iter_001.pt"
    (run / "checkpoints" / "iter_001.pt.sha256").unlink()  # as a file saved by hand would be
    ckpt.write_bytes(os.urandom(5000))
    line = fails(["evaluate", run, "--no-progress"], capsys, "iter_001.pt", "corrupt")
    assert "refused" not in line
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    torch.save({"format": "course_lib.models.DynamicsModel", "x": Payload()}, ckpt)
    line = fails(["evaluate", run, "--no-progress"], capsys, "iter_001.pt", "refused",
                 "could run code")
    assert "corrupt" not in line and not marker.exists()


def test_a_kill_between_checksum_and_checkpoint_leaves_a_run_that_resumes(made, run):
    rows = read_progress(run)
    (run / "checkpoints" / "iter_001.pt").unlink()        # its checksum was written first
    for p in (run / "episodes" / "iter_001").glob("eval_*"):
        p.unlink()
    assert main(["train", "--resume", "--out", str(run), "--quiet", "--no-progress"]) == 0
    assert read_progress(run)[-1]["ep_return"] == rows[-1]["ep_return"]
    weights = [torch.load(r / "checkpoints" / "iter_001.pt")["state_dict"] for r in (run, made)]
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[1])
    assert DynamicsModel.load(run / "checkpoints" / "iter_001.pt")  # its checksum matches


# ------------------------------------------------------------------ starting a run
def test_env_kwargs_are_checked_against_the_constructor_before_a_folder_exists(tmp_path, capsys):
    out = tmp_path / "new"
    fails(["train", *TINY, "--out", out, "--env-kwargs", '{"nosuch": 1}'], capsys,
          "env_kwargs", "nosuch", "PointMass-v0")
    assert not out.exists()
    fails(["train", *TINY, "--out", out, "--env-kwargs", '{"dt": -1}'], capsys, "dt")
    assert not out.exists()
    assert main(["train", *TINY, "--out", str(out), "--env-kwargs", '{"dt": 0.05}']) == 0


def test_a_tampered_config_with_bad_env_kwargs_fails_resume_unchanged(run, capsys):
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "env_kwargs": {"nosuch": 1}}))
    before = snapshot(run)
    fails(["train", "--resume", "--out", run, "--iterations", "2"], capsys, "nosuch")
    fails(["evaluate", run], capsys, "nosuch")
    assert snapshot(run) == before


def test_the_grid_is_refused_by_train_with_the_ids_it_can_train(tmp_path, capsys):
    from course_lib.mpc import make_config, train

    out = tmp_path / "grid"
    line = fails(["train", *TINY, "--env", "course_lib/Grid-v0", "--out", out], capsys,
                 "Grid-v0", "discrete", PM)
    assert "course_lib/Grid-v0'" not in line.split("expected")[1]
    with pytest.raises(ValueError, match="Box"):
        train(make_config("fast", env_id="course_lib/Grid-v0"), out=out)
    assert not out.exists()


def test_out_at_a_folder_of_other_files_or_at_a_file_is_refused(tmp_path, capsys):
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("my notes")
    before = snapshot(other)
    fails(["train", *TINY, "--out", other], capsys, "notes.txt", "no run")
    assert snapshot(other) == before
    fails(["baseline", "trpo", "--env", PM, "--steps", "10", "--out", other], capsys,
          "notes.txt")
    assert snapshot(other) == before
    file = tmp_path / "file"
    file.write_text("x")
    line = fails(["train", *TINY, "--out", file], capsys, "is a file")
    assert "Errno" not in line
    line = fails(["train", *TINY, "--out", file / "run"], capsys, "file")
    assert "Errno" not in line and file.read_text() == "x"
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / ".DS_Store").write_bytes(b"\0")  # what a file browser leaves: still empty
    assert main(["train", *TINY, "--out", str(empty)]) == 0


def test_baseline_reads_the_folder_before_it_writes(run, tmp_path, capsys):
    before = snapshot(run)
    fails(["baseline", "trpo", "--env", PM, "--steps", "10", "--out", run], capsys,
          "not a TRPO")
    assert snapshot(run) == before
    trpo = tmp_path / "trpo"
    args = ["baseline", "trpo", "--env", PM, "--n-steps", "32", "--quiet", "--out", str(trpo)]
    assert main([*args, "--steps", "64"]) == 0
    assert main([*args, "--steps", "96"]) == 0           # a TRPO run resumes (and extends)
    state = trpo / "checkpoints" / "state.json"
    assert json.loads(state.read_text())["env_steps"] >= 96
    good = state.read_bytes()
    state.write_text('{"env_steps": "many"}')
    before = snapshot(trpo)
    fails([*args, "--steps", "128"], capsys, "state.json", "env_steps")
    assert snapshot(trpo) == before
    state.write_bytes(good)
    zipped = trpo / "checkpoints" / "trpo.zip"
    zipped.write_bytes(zipped.read_bytes()[:100])          # a truncated checkpoint
    before = snapshot(trpo)
    fails([*args, "--steps", "128"], capsys, "trpo.zip")
    assert snapshot(trpo) == before                         # config.json's steps unchanged


# ------------------------------------------------------------------ compare and the system
def test_compare_writes_nowhere_it_was_not_asked_to(run, tmp_path, capsys):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, "-m", "course_lib", "compare", str(run)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "--out" in done.stderr and "Traceback" not in done.stderr
    assert not list(cwd.iterdir())
    fails(["compare", run, "--out", tmp_path / "fig.nosuch"], capsys, "--out", ".png")
    assert main(["compare", str(run), "--out", str(tmp_path / "a" / "fig.png")]) == 0
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["fig.png"]


@pytest.mark.parametrize("err, words", [
    (PermissionError(errno.EACCES, "Permission denied", "/x/run"), "/x/run: permission denied"),
    (OSError(errno.ENOSPC, "No space left on device", "/x/run/a.pt"), "the disk is full"),
    (FileExistsError(errno.EEXIST, "File exists", "/x/f"), "/x/f: already exists"),
    (FileExistsError("/x: already holds a run"), "/x: already holds a run"),
])
def test_file_system_errors_read_as_plain_sentences(err, words):
    assert words in plain(err)
    assert "Errno" not in plain(err)
