"""The run folder: everything a run leaves behind, written so that a kill loses nothing.

Layout (docs/design.md, "Run folder")::

    RUN/config.json                 the RunConfig
    RUN/versions.json               Python's and the libraries' versions it started with
    RUN/progress.csv                one row per episode (COLUMNS, then EXTRAS)
    RUN/episodes/iter_001/random_0000.npz   a collected episode: transitions + its row
    RUN/episodes/iter_002/eval_0000.json    an evaluation episode: its row
    RUN/curves/fit_001.json         the learning curve of each model fit
    RUN/checkpoints/iter_001.pt     the model after each iteration's fit (+ .sha256 beside it)
    RUN/figures/*.png               the loop's figures
    RUN/summary.json                the final evaluation, when the run is complete

Every file is written to a temporary name and renamed into place, so it exists whole or
not at all. The episode files are the truth: progress.csv and the replay buffer are
rebuilt from them, so a killed run resumes where it stopped (only the work in flight is
redone). Every file is read here (checkpoints in `course_lib.models.checkpoint`): a damaged
one raises `RunFileError`, one line naming the file, the line or field, and what was expected.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from course_lib.models.checkpoint import atomic_write
from course_lib.mpc.config import RunConfig

COLUMNS = ["iteration", "episode", "env_steps", "ep_return", "ep_cost", "goals", "plan_ms",
           "wall_s", "train_loss", "val_loss"]
EXTRAS = ["phase", "ep_steps", "decisions"]
PHASES = ("random", "mpc", "eval")
_ARRAYS = ("states", "actions", "next_states", "rewards", "costs", "dones")
ROW, CURVE = (*COLUMNS, "ep_steps"), ("train_loss", "test_loss")  # fields of numbers


class RunFileError(ValueError):
    """A run folder's file that does not hold what it should (the message names it)."""


def read_text(path) -> str:
    """A text file of a run folder; `RunFileError` for bytes that are not UTF-8."""
    data = Path(path).read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise RunFileError(f"{path}: byte {err.start} is {data[err.start:err.start + 1]!r}, "
                           "not UTF-8 text; expected a text file written by course_lib") from None


def read_json(path, numbers=(), lists: bool = False) -> dict:
    """A JSON object from ``path`` whose fields ``numbers`` hold numbers (lists of them)."""
    try:
        return check_numbers(path, json.loads(read_text(path)), numbers, lists)
    except json.JSONDecodeError as err:
        raise RunFileError(f"{path}: line {err.lineno} column {err.colno}: {err.msg}; "
                           "expected JSON written by course_lib") from None


def check_numbers(where, data, numbers, lists: bool = False) -> dict:
    if not isinstance(data, dict):
        raise RunFileError(f"{where}: got a JSON {type(data).__name__}, expected an object")
    for name in numbers:
        value = data.get(name)
        values = (value if isinstance(value, list) else [None]) if lists else [value]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            raise RunFileError(f"{where}: field {name!r}: got {value!r:.60}, expected "
                               + ("a list of numbers" if lists else "a number"))
    return data


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temporary file, then rename)."""
    atomic_write(path, lambda f: f.write(text.encode()))


def atomic_write_json(path, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, allow_nan=True) + "\n")


def atomic_savez(path, **arrays) -> None:
    atomic_write(path, lambda f: np.savez(f, **arrays))


@contextlib.contextmanager
def run_lock(path):
    """Hold ``path/.lock`` while a process writes the run: a second process on the same
    folder would interleave episodes and checkpoints. A lock left by a dead process (a kill)
    is taken over; one held by a live process raises FileExistsError naming its pid."""
    lock = Path(path) / ".lock"
    lock.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and _alive(pid):
                raise FileExistsError(f"{path}: this run folder is in use by process {pid}") \
                    from None
            lock.unlink(missing_ok=True)  # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        try:
            yield
        finally:
            lock.unlink(missing_ok=True)
        return
    raise FileExistsError(f"{path}: could not take the run folder's lock")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# The libraries whose versions decide a run's numbers (MuJoCo's physics changes between
# releases, and so can PyTorch's kernels).
VERSIONED = ("course_lib", "mujoco", "torch", "numpy", "gymnasium", "scikit-learn")


def library_versions() -> dict:
    """Python's version and those of the `VERSIONED` libraries installed here."""
    import platform
    from importlib import metadata

    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


class RunFolder:
    """Read and write one run's folder (see the module docstring for the layout)."""

    def __init__(self, path):
        self.path = Path(path)

    # ------------------------------------------------------------ config
    @property
    def config_path(self) -> Path:
        return self.path / "config.json"

    @classmethod
    def fresh(cls, path) -> RunFolder:
        """A new run's folder, nothing written: refuses a file, a run, a folder of other files."""
        folder = cls(path)
        if folder.path.exists() and not folder.path.is_dir():
            raise FileExistsError(f"{path}: is a file; a run needs a folder (another --out)")
        if folder.config_path.exists():
            raise FileExistsError(f"{path}: already holds a run; resume it with --resume, "
                                  "or choose another --out")
        names = [p.name for p in folder.path.iterdir()] if folder.path.exists() else []
        others = sorted(n for n in names if not n.startswith("."))  # .DS_Store and the like
        if others:
            raise FileExistsError(f"{path}: holds other files ({', '.join(others[:3])}) and no "
                                  "run; a run needs a new or empty folder (another --out)")
        return folder

    @classmethod
    def create(cls, path, config: RunConfig) -> RunFolder:
        """Start a new run folder (see `fresh`), config.json first: a run from its first file."""
        folder = cls.fresh(path)
        folder.path.mkdir(parents=True, exist_ok=True)
        atomic_write_text(folder.config_path, config.to_json() + "\n")
        atomic_write_json(folder.path / "versions.json", library_versions())
        return folder

    def versions(self) -> dict | None:
        """The versions the run started with (None for a run from before they were kept)."""
        path = self.path / "versions.json"
        return read_json(path) if path.exists() else None

    def version_changes(self) -> dict:
        """``{name: (then, now)}`` for each library whose version differs from the run's
        start (empty when none does, or the run kept no versions)."""
        then = self.versions() or {}
        now = library_versions()
        return {k: (then[k], now.get(k)) for k in then if then[k] != now.get(k)}

    @classmethod
    def open(cls, path) -> RunFolder:
        folder = cls(path)
        if not folder.config_path.exists():
            raise FileNotFoundError(f"{folder.path}: no run here (no config.json)")
        return folder

    def config(self, config_class: type = RunConfig) -> RunConfig:
        data = read_json(self.config_path)
        try:
            return config_class.from_dict(data)
        except ValueError as err:
            raise ValueError(f"{self.config_path}: {err}") from None

    def save_config(self, config: RunConfig) -> None:
        atomic_write_text(self.config_path, config.to_json() + "\n")

    # ------------------------------------------------------------ episodes
    def episode_path(self, iteration: int, phase: str, index: int) -> Path:
        ext = "json" if phase == "eval" else "npz"
        return self.path / "episodes" / f"iter_{iteration:03d}" / f"{phase}_{index:04d}.{ext}"

    def count(self, iteration: int, phase: str) -> int:
        """How many consecutive episodes of this phase are complete (0, 1, ... n-1 present)."""
        n = 0
        while self.episode_path(iteration, phase, n).exists():
            n += 1
        return n

    def save_episode(self, iteration: int, phase: str, index: int, row: dict,
                     episode=None) -> None:
        """Commit one episode: its transitions (collection phases) and its progress row."""
        path = self.episode_path(iteration, phase, index)
        if phase == "eval":
            atomic_write_json(path, row)
            return
        arrays = {name: getattr(episode, name) for name in _ARRAYS}
        atomic_savez(path, row=np.array(json.dumps(row)), **arrays)

    def load_episode(self, iteration: int, phase: str, index: int) -> tuple[dict, dict]:
        """(row, arrays) of a collected episode (the zip reader checks their CRC-32s)."""
        path = self.episode_path(iteration, phase, index)
        try:
            with np.load(path, allow_pickle=False) as z:
                row = json.loads(str(z["row"]))
                arrays = {name: z[name] for name in _ARRAYS}
        except Exception as err:  # zip, zlib, JSON and format errors alike
            if isinstance(err, OSError):
                raise
            raise RunFileError(f"{path}: not a readable episode ({type(err).__name__}: "
                               f"{err}); expected the arrays and row of one episode") from None
        return check_numbers(f"{path} (its row)", row, ROW), arrays

    def rows(self) -> list[dict]:
        """Every committed episode's row, in run order (iteration, then collection, eval)."""
        out = []
        for it in self.iterations_started():
            for phase in PHASES:
                for i in range(self.count(it, phase)):
                    path = self.episode_path(it, phase, i)
                    if phase == "eval":
                        out.append(read_json(path, ROW))
                    else:
                        out.append(self.load_episode(it, phase, i)[0])
        return out

    def iterations_started(self) -> list[int]:
        root = self.path / "episodes"
        if not root.exists():
            return []
        return sorted(int(p.name[5:]) for p in root.glob("iter_*") if p.name[5:].isdigit())

    def write_progress(self, rows: list[dict]) -> None:
        """Rewrite progress.csv from the rows (atomically; a few KB even for long runs). A
        loop's rows all carry EXTRAS, so the header of no rows yet has them too: the file's
        first lines stay the same as rows come."""
        buf = io.StringIO()
        extras = [k for k in EXTRAS if not rows or any(k in r for r in rows)]
        more = sorted({k for r in rows for k in r} - set(COLUMNS) - set(EXTRAS))
        writer = csv.DictWriter(buf, fieldnames=COLUMNS + extras + more, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(v) for k, v in row.items()})
        atomic_write_text(self.path / "progress.csv", buf.getvalue())

    # ------------------------------------------------------------ fits
    def checkpoint_path(self, iteration: int) -> Path:
        return self.path / "checkpoints" / f"iter_{iteration:03d}.pt"

    def curve_path(self, iteration: int) -> Path:
        return self.path / "curves" / f"fit_{iteration:03d}.json"

    def save_curve(self, iteration: int, curve: dict) -> None:
        atomic_write_json(self.curve_path(iteration), curve)

    def curves(self) -> dict[int, dict]:
        """Learning curve of every completed fit, by iteration."""
        root = self.path / "curves"
        out = {}
        for p in sorted(root.glob("fit_*.json")) if root.exists() else []:
            out[int(p.stem[4:])] = read_json(p, CURVE, lists=True)
        return out

    def checkpoints(self) -> list[int]:
        """The iterations that have a checkpoint, in order."""
        root = self.path / "checkpoints"
        return sorted(int(p.stem[5:]) for p in root.glob("iter_*.pt")) if root.exists() else []

    def latest_checkpoint(self) -> tuple[int, Path] | None:
        found = self.checkpoints()
        return (found[-1], self.checkpoint_path(found[-1])) if found else None

    def checkpoint(self, iteration: int | None = None) -> tuple[int, Path]:
        """(iteration, path) of the model saved after ``iteration`` (None: the latest);
        FileNotFoundError before the first fit, ValueError for an iteration not saved."""
        found = self.latest_checkpoint()
        if found is None:
            raise FileNotFoundError(f"{self.path}: no checkpoint yet (no fit has finished)")
        if iteration is None:
            return found
        path = self.checkpoint_path(iteration)
        if not path.exists():
            raise ValueError(f"iteration: got {iteration}, but {path} does not exist")
        return iteration, path

    @property
    def figures(self) -> Path:
        return self.path / "figures"


def _cell(value):
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return value


def read_progress(path) -> list[dict]:
    """progress.csv of a run folder (or the file itself) as rows of numbers and strings;
    `RunFileError` naming the line for a header, row or number that is not one."""
    p = Path(path)
    p = p / "progress.csv" if p.is_dir() else p
    if not p.exists():
        raise FileNotFoundError(f"{p}: no progress.csv (is this a run folder?)")
    reader = csv.reader(io.StringIO(read_text(p), newline=""))
    try:
        table = [(reader.line_num, cells) for cells in reader]
    except csv.Error as err:
        raise RunFileError(f"{p} line {reader.line_num}: {err}; expected CSV") from None
    header = table[0][1] if table else []
    if header[: len(COLUMNS)] != COLUMNS:
        raise RunFileError(f"{p} line 1: got {','.join(header)[:50]!r}, expected the header "
                           f"{','.join(COLUMNS)},...")
    for line, cells in table[1:]:
        if len(cells) != len(header):
            raise RunFileError(f"{p} line {line}: got {len(cells)} values, expected "
                               f"{len(header)} (one per column of the header)")
    return [{k: _parse(v, k, f"{p} line {line}") for k, v in zip(header, cells, strict=True)}
            for line, cells in table[1:]]


def _parse(text: str, column: str, where: str):
    if text == "":
        return float("nan")
    try:
        number = float(text)
    except ValueError:
        if column in (*ROW, "decisions"):
            raise RunFileError(f"{where}, column {column}: got {text!r:.40}, expected a "
                               "number") from None
        return text
    return int(number) if number.is_integer() and "." not in text and "e" not in text else number
