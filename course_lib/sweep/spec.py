"""A sweep file read and checked: every trial's config and every step, before anything runs.

A sweep file is TOML (see ``sweeps/ci.toml`` and the README's section on sweeps)::

    preset = "fast"                     # required: a preset of the config class
    env = "course_lib/PointMass-v0"     # optional: the preset's env otherwise
    mode = "ci"                         # optional: COURSE_LIB_MODE otherwise
    config = "course_lib.mpc:RunConfig" # the config class; its module has make_config
    seeds = [0, 1]
    settings = {iterations = 2}         # the same for every trial
    [resources]
    cpus = 1                            # Ray CPUs per trial
    threads = 1                         # torch threads per trial (default: Ray's, = cpus)
    [grid]                              # every combination (or [[trial]] tables: a list)
    horizon = [3, 6]

Each trial is a setting and a seed; its run folder is ``OUT/NAME``, named from the
settings that vary and the seed (``horizon-3_s0``) or by the list entry's ``name``
(``car_best_s{seed}``). ``[[step]]`` tables are commands (``python -m MODULE ARGS``) run
after the trials their arguments name. Every mistake is one line naming the key.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import itertools
import re
from dataclasses import dataclass
from pathlib import Path

from course_lib.modes import MODES
from course_lib.sweep.steps import read_steps
from course_lib.validation import check_choice, check_int

TOP = ("config", "preset", "env", "mode", "seeds", "settings", "resources", "grid", "trial",
       "step", "committed", "forker", "description")
TRIAL_KEYS = ("name", "seeds", "env", "preset", "fork")
DEFAULT_CONFIG = "course_lib.mpc:RunConfig"


@dataclass
class Trial:
    """One run folder of the sweep: a setting (``key``, shared by its seeds) and a seed."""

    name: str
    key: str                    # the setting's label (the same for every seed)
    varied: dict                # the varied fields' values
    seed: int
    config: object              # the RunConfig (subclass) it starts from
    saved: str | None = None    # a committed config.json it starts from instead
    fork: dict | None = None    # {"from": trial name, "at": N, "refit": bool, "settings": {}}


@dataclass
class Sweep:
    out: Path
    config_class: type
    trials: list
    steps: list
    varied: list                # the names of the fields that vary between settings
    cpus: float = 1.0
    forker: str | None = None


def _where(key: str, value, expected: str) -> ValueError:
    return ValueError(f"{key}: got {value!r}, expected {expected}")


def load(path, out) -> Sweep:
    """The sweep of the file ``path`` into the folder ``out``; ValueError (one line naming
    the key) for any mistake. Reads nothing but the file, the classes it names and any
    committed configs."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"SPEC: got {str(path)!r}, expected a sweep file (TOML)")
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{path}: not valid TOML ({err})") from None
    return parse(data, out, path.parent)


def parse(data: dict, out, base=None) -> Sweep:
    """The sweep of a sweep file's parsed ``data`` into the folder ``out``; ``base`` is
    the folder that ``committed`` is relative to (the sweep file's)."""
    out = Path(out).resolve()
    _known("sweep file", data, TOP)
    cls, make = import_config(data.get("config", DEFAULT_CONFIG))
    mode = data.get("mode")
    if mode is not None:
        check_choice("mode", mode, MODES)
    names = cls.flat_names()
    fixed = _table(data, "settings")
    _check_names("settings", fixed, names)
    resources = _table(data, "resources")
    _known("resources", resources, ("cpus", "threads"))
    cpus = resources.get("cpus", 1)
    if isinstance(cpus, bool) or not isinstance(cpus, (int, float)) or cpus <= 0:
        raise _where("resources.cpus", cpus, "a number > 0")
    threads = resources.get("threads")  # None: the config's (Ray sets OMP_NUM_THREADS)
    if threads is not None:
        check_int("resources.threads", threads, 1)
    cases = _cases(data, names)
    varied = sorted({k for c in cases for k in c["settings"]
                     if len({repr(o["settings"].get(k)) for o in cases}) > 1})
    common = {"preset": data.get("preset"), "env": data.get("env"),
              "seeds": data.get("seeds", [0])}
    committed = data.get("committed")
    if committed is not None:
        if not isinstance(committed, str):
            raise _where("committed", committed, "a folder of committed run folders")
        committed = str(Path(base or ".", committed))
    trials, keys = [], set()
    for index, case in enumerate(cases):
        made = _trials(case, index, common, varied, fixed, threads, mode, make, cls, out,
                       committed)
        key, n = made[0].key, 2
        while made[0].key in keys:  # two list entries of one name template
            made[0].key = f"{key} ({n})"
            n += 1
        for t in made:
            t.key = made[0].key
        keys.add(made[0].key)
        trials += made
    seen = {}
    for t in trials:
        if t.name in seen:
            raise ValueError(f"trial.name: {t.name!r} names two trials ({seen[t.name]} and "
                             f"{t.key}); add {{seed}} or a setting to the name")
        seen[t.name] = t.key
    forker = data.get("forker")
    forks = [t for t in trials if t.fork]
    if forks:
        if forker is None:
            raise ValueError("forker: got nothing, expected 'module:function' for the "
                             f"forked trial {forks[0].name!r}")
        import_attr("forker", forker)
    for t in forks:
        if t.fork["from"] not in seen:
            raise _where(f"trial {t.name}: fork.from", t.fork["from"], "a trial of this sweep")
    fork_order(trials)  # refuses a cycle of forks
    steps = read_steps(data.get("step", []), out, list(seen))
    return Sweep(out, cls, trials, steps, varied, float(cpus), forker)


def fork_order(trials) -> list:
    """The trials, each fork after the trial it forks."""
    by_name = {t.name: t for t in trials}
    order, placed = [], set()

    def place(t, path=()):
        if t.name in placed:
            return
        if t.name in path:
            raise ValueError(f"trial {t.name}: fork.from makes a cycle "
                             f"({' -> '.join((*path, t.name))})")
        if t.fork:
            place(by_name[t.fork["from"]], (*path, t.name))
        placed.add(t.name)
        order.append(t)

    for t in trials:
        place(t)
    return order


def import_attr(key: str, target):
    """``"package.module:name"`` -> that object; ValueError naming ``key``."""
    if not isinstance(target, str) or target.count(":") != 1:
        raise _where(key, target, "'package.module:Name'")
    module, name = target.split(":")
    try:
        found = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        raise _where(key, target, "an importable 'package.module:Name'") from None
    return found


def import_config(target) -> tuple[type, object]:
    """The config class a sweep names and its module's ``make_config``."""
    from course_lib.mpc.config import RunConfig

    cls = import_attr("config", target)
    module = importlib.import_module(target.split(":")[0])
    make = getattr(module, "make_config", None)
    if not (isinstance(cls, type) and issubclass(cls, RunConfig)) or make is None:
        raise _where("config", target, "a RunConfig class whose module has make_config")
    return cls, make


def _known(where: str, table: dict, keys, extra=()) -> None:
    for key in table:
        if key not in keys and key not in extra:
            close = difflib.get_close_matches(key, [*keys, *extra], n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"{where}: unknown key {key!r}{hint}; expected one of "
                             f"{sorted(keys)}" + (" or a setting" if extra else ""))


def _table(data: dict, key: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise _where(key, value, "a table")
    return value


def _check_names(where: str, settings: dict, names) -> None:
    for key in settings:
        if key not in names:
            close = difflib.get_close_matches(key, list(names), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(f"{where}.{key}: not a setting of the config class{hint}")
        if key == "seed":
            raise ValueError(f"{where}.seed: give seeds = [...] instead")


def _cases(data: dict, names) -> list[dict]:
    """The settings of the sweep: the grid's combinations, or the [[trial]] list."""
    grid, listed = _table(data, "grid"), data.get("trial", [])
    if grid and listed:
        raise ValueError("grid: a sweep has a grid or [[trial]] tables, not both")
    if not isinstance(listed, list) or not all(isinstance(t, dict) for t in listed):
        raise _where("trial", listed, "[[trial]] tables")
    if grid:
        _check_names("grid", grid, names)
        for key, values in grid.items():
            if not isinstance(values, list) or not values:
                raise _where(f"grid.{key}", values, "a non-empty list of values")
        combos = itertools.product(*grid.values())
        return [{"settings": dict(zip(grid, c, strict=True))} for c in combos]
    cases = []
    for i, entry in enumerate(listed):
        _known(f"trial {i + 1}", entry, TRIAL_KEYS, names)
        settings = {k: v for k, v in entry.items() if k not in TRIAL_KEYS}
        _check_names(f"trial {i + 1}", settings, names)
        cases.append({"settings": settings, **{k: entry[k] for k in TRIAL_KEYS if k in entry}})
    return cases or [{"settings": {}}]


def _trials(case, index, common, varied, fixed, threads, mode, make, cls, out, committed):
    where = f"trial {index + 1}" if "name" in case or "fork" in case else "grid"
    preset = case.get("preset", common["preset"])
    if preset is None:
        raise ValueError("preset: got nothing, expected a preset name (preset = \"fast\")")
    env = case.get("env", common["env"])
    seeds = case.get("seeds", common["seeds"])
    if not isinstance(seeds, list) or not seeds:
        raise _where(f"{where}: seeds" if "seeds" in case else "seeds", seeds,
                     "a non-empty list of integers >= 0")
    for s in seeds:
        check_int("seeds", s, 0)
    settings = {**fixed, **case["settings"]}
    shown = {k: settings[k] for k in varied if k in settings}
    key = case.get("name") or "_".join(f"{k}-{_text(v)}" for k, v in shown.items()) or "base"
    label = ", ".join(f"{k}={v}" for k, v in shown.items())
    fork = _fork(case, where) if "fork" in case else None
    trials = []
    for seed in seeds:
        if "name" in case:
            name = _name(where, case["name"], seed)
        else:
            name = f"{key}_s{seed}" if key != "base" else f"s{seed}"
        values = {"progress": False, **settings, "seed": seed}
        if threads is not None:
            values.setdefault("threads", threads)
        if env is not None:
            values["env_id"] = env
        this = fork and {**fork, "from": fork["from"].replace("{seed}", str(seed)),
                         "settings": {k: v for k, v in values.items()
                                      if k not in ("seed", "env_id")}}
        config = _make(where, label or key, make, preset, mode, values)
        saved = None
        if committed is not None and (Path(committed) / name / "config.json").is_file():
            saved = str((Path(committed) / name / "config.json").resolve())
        trials.append(Trial(name, key.replace("{seed}", "*"), shown, seed, config, saved,
                            this))
        _check_folder(out / name, trials[-1], cls)
    return trials


def _make(where, label, make, preset, mode, values):
    """The trial's config (a fork's settings are checked on the preset's config here; they
    change its source's config when it runs)."""
    try:
        return make(preset, mode=mode, **values)
    except ValueError as err:
        raise ValueError(f"{where} ({label or 'the base setting'}): {err}") from None
    except TypeError as err:
        raise ValueError(f"{where}: {err}") from None


def _fork(case, where) -> dict:
    fork = case["fork"]
    if not isinstance(fork, dict) or not isinstance(fork.get("from"), str):
        raise _where(f"{where}: fork", fork, "{from = \"trial name\", at = N}")
    _known(f"{where}: fork", fork, ("from", "at", "refit"))
    check_int(f"{where}: fork.at", fork.get("at"), 1)
    if not isinstance(fork.get("refit", False), bool):
        raise _where(f"{where}: fork.refit", fork["refit"], "true or false")
    return {"from": fork["from"], "at": fork["at"], "refit": fork.get("refit", False)}


def _name(where: str, template, seed: int) -> str:
    if not isinstance(template, str) or not re.fullmatch(r"[\w.{}-]+", template):
        raise _where(f"{where}: name", template, "letters, digits, '_', '-', '.' and {seed}")
    return template.replace("{seed}", str(seed))


def _text(value) -> str:
    """A setting's value as a piece of a folder name."""
    if isinstance(value, (list, tuple)):
        return "x".join(_text(v) for v in value)
    text = str(value).split("/")[-1]
    return re.sub(r"[^\w.]+", "", text) or "none"


def _check_folder(path: Path, trial: Trial, cls) -> None:
    """A folder that holds a run of other settings is refused (its rows would not be the
    spec's); a shorter run of the same settings is extended, a longer one kept."""
    if trial.fork or trial.saved or not (path / "config.json").is_file():
        return
    import json

    try:
        have = cls.from_dict(json.loads((path / "config.json").read_text()))
    except ValueError:
        have = None
    loose = ("iterations", "progress", "verbose")
    a = {k: v for k, v in _flat(have).items() if k not in loose} if have else None
    b = {k: v for k, v in _flat(trial.config).items() if k not in loose}
    if a != b:
        diff = sorted(k for k in b if a is None or a.get(k) != b[k])
        raise ValueError(f"trial {trial.name}: {path} holds a run of other settings "
                         f"({', '.join(diff[:4])}); use another --out")


def _flat(config) -> dict:
    return {k: config.get(k) for k in config.flat_names()}
