"""Commands ``train``, ``evaluate`` and ``compare`` (thesis 3.3-3.5)::

    python -m course_lib train --env course_lib/SafeCarGoal1-v0 --preset fast --planner rs \\
        --seed 0 --out runs/car-rs                      # any RunConfig value: --horizon 8 ...
    python -m course_lib train --out runs/car-rs --resume   # after Ctrl-C or a kill
    python -m course_lib evaluate runs/car-rs --episodes 10
    python -m course_lib compare runs/car-rs runs/car-cem --out compare.png   # --out required

Every value is checked by `RunConfig`: a bad one ends in one line ``error: NAME: got ...,
expected ...`` and exit code 2. A package that extends `RunConfig` gets the same commands
over its own config class and presets with `register(subparsers, Settings(...))`.
"""

from __future__ import annotations

import json
import typing
from dataclasses import dataclass
from pathlib import Path

from course_lib.mpc.config import PRESETS, RunConfig, make_config

# RunConfig settings with their own spelling on the command line (or none).
_SPECIAL = {"env_id", "progress", "verbose"}


@dataclass(frozen=True)
class Settings:
    """What the commands build runs from: a config class, its presets, and the function
    that makes a preset's config (``make(preset, **overrides)``)."""

    config_class: type = RunConfig
    presets: tuple = tuple(PRESETS)
    make: typing.Callable = make_config


CORE = Settings()


def _hints(config_class) -> dict[str, str]:
    """Every flat setting name -> the text of its type hint."""
    out = {}
    for name, group in config_class.flat_names().items():
        owner = config_class if group is None else config_class.GROUPS[group]
        out[name] = str(typing.get_type_hints(owner)[name])
    return out


def _option_names(config_class) -> list[str]:
    return [n for n in config_class.flat_names() if n not in _SPECIAL]


def _default(config_class, name: str):
    return config_class().get(name)


def _convert(config_class, name: str, text: str):
    """A command-line string -> the setting's type; ValueError naming the option."""
    hint = _hints(config_class)[name]
    option = "--" + name.replace("_", "-")
    try:
        if text.lower() in ("none", "null") and "None" in hint:
            return None
        if "dict" in hint:
            value = json.loads(text)
            if not isinstance(value, dict):
                raise ValueError
            return value
        if "tuple" in hint:
            return tuple(int(v) for v in text.replace(" ", "").split(",") if v)
        if "list" in hint and text.lstrip().startswith("["):
            return list(json.loads(text))
        if "bool" in hint:
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if "int" in hint and "float" not in hint:
            return int(text)
        if "float" in hint:
            return float(text)
        return text
    except ValueError:
        kind = {"dict": "a JSON object", "tuple": "comma-separated integers like 500,500,500",
                "bool": "true or false", "float": "a number", "int": "an integer"}
        expected = next((v for k, v in kind.items() if k in hint), "a value")
        raise ValueError(f"{option}: got {text!r}, expected {expected}") from None


def given_settings(args, settings: Settings) -> dict:
    """The settings given on the command line, converted."""
    cls = settings.config_class
    return {n: _convert(cls, n, getattr(args, n)) for n in _option_names(cls)
            if getattr(args, n, None) is not None}


def _config_from_args(args, settings: Settings) -> tuple[RunConfig, dict]:
    overrides = {**given_settings(args, settings), **quiet_overrides(args)}
    if args.env is not None:
        overrides["env_id"] = args.env
    if getattr(args, "config", None) is not None:
        if args.preset is not None:
            raise ValueError("--config: starts from a saved config instead of a preset; "
                             f"drop --preset {args.preset}")
        return _saved_config(args.config, settings).replace(**overrides), overrides
    preset = "fast" if args.preset is None else args.preset
    if preset not in settings.presets:
        raise ValueError(f"--preset: got {preset!r}, expected one of "
                         f"{sorted(settings.presets)}")
    return settings.make(preset, **overrides), overrides


def _saved_config(path, settings: Settings) -> RunConfig:
    """The RunConfig of a run's config.json (or of the run folder that holds one)."""
    from course_lib.mpc.runfolder import read_json

    path = Path(path)
    if path.is_dir():
        path = path / "config.json"
    if not path.is_file():
        raise ValueError(f"--config: got {str(path)!r}, expected a run's config.json or "
                         "the run folder that holds one")
    data = read_json(path)
    try:
        return settings.config_class.from_dict(data)
    except ValueError as err:
        raise ValueError(f"--config: {path}: {err}") from None


# Registered, but not for the learning loop: the grid's states and actions are discrete
# (a tabular CMDP, solved exactly in the lessons); the loop plans continuous actions.
DISCRETE = ("course_lib/Grid-v0",)


def trainable_env_ids() -> list[str]:
    from course_lib.envs.registration import ENV_IDS

    return [i for i in ENV_IDS if i not in DISCRETE]


def _check_env(env_id: str) -> None:
    if env_id in DISCRETE:
        raise ValueError(f"--env: got {env_id!r}, a tabular CMDP with discrete actions, which "
                         f"the loop cannot plan for; expected one of {trainable_env_ids()}")
    if env_id not in trainable_env_ids():
        raise ValueError(f"--env: got {env_id!r}, expected one of {trainable_env_ids()}")


def quiet_overrides(args) -> dict:
    """--no-progress and --quiet as the overrides a resumed run may take."""
    return {**({"progress": False} if args.no_progress else {}),
            **({"verbose": False} if args.quiet else {})}


def cmd_train(args) -> int:
    from course_lib.mpc.loop import train

    settings = args.settings
    if args.resume:
        if args.out is None:
            raise ValueError("--resume: needs --out RUN, the folder of the run to continue")
        given = set(given_settings(args, settings))
        if given - {"iterations"} or args.env is not None:
            bad = sorted(given - {"iterations"}) + (["env"] if args.env is not None else [])
            raise ValueError(f"--resume: the run keeps its own config; cannot change {bad}")
        overrides = quiet_overrides(args)
        if args.iterations is not None:
            overrides["iterations"] = _convert(settings.config_class, "iterations",
                                               args.iterations)
        train(out=args.out, resume=True, config_class=settings.config_class, **overrides)
        return 0
    config, _ = _config_from_args(args, settings)
    _check_env(config.env_id)
    out = args.out or (f"runs/{config.env_id.split('/')[-1]}-{config.plan.planner}"
                       f"-s{config.seed}")
    train(config, out=out)
    return 0


def cmd_evaluate(args) -> int:
    from course_lib.mpc.loop import evaluate

    episodes = None if args.episodes is None else parse_int("--episodes", args.episodes, 1)
    iteration = None if args.iteration is None else parse_int("--iteration", args.iteration, 1)
    seed = None if args.seed is None else parse_int("--seed", args.seed, 0)
    result = evaluate(args.run, episodes=episodes, iteration=iteration, seed=seed,
                      progress=not args.no_progress,
                      config_class=args.settings.config_class)
    print(f"{args.run} (iteration {result['iteration']}, {len(result['episodes'])} episodes): "
          f"J_r {result['ep_return_mean']:.2f} +- {result['ep_return_std']:.2f}, "
          f"J_c {result['ep_cost_mean']:.2f} +- {result['ep_cost_std']:.2f}, "
          f"goals {result['goals_mean']:.2f}")
    return 0


def cmd_compare(args) -> int:
    from matplotlib.backend_bases import FigureCanvasBase

    from course_lib.mpc.plots import plot_compare

    out = Path(args.out)
    kinds = sorted("." + k for k in FigureCanvasBase.get_supported_filetypes())
    if out.suffix.lower() not in kinds or out.is_dir():
        raise ValueError(f"--out: got {args.out!r}, expected a figure file name ending in one "
                         f"of {kinds}")
    for run in args.runs:
        if not (Path(run) / "progress.csv").exists():
            raise FileNotFoundError(f"{run}: no progress.csv (is this a run folder?)")
    labels = args.labels.split(",") if args.labels else None
    fig = plot_compare(args.runs, labels=labels)  # reads and checks every run first
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    try:
        fig.savefig(tmp, dpi=110)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    print(f"wrote {out}")
    return 0


def parse_int(option: str, text, minimum: int) -> int:
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise ValueError(f"{option}: got {text!r}, expected an integer >= {minimum}") from None
    if value < minimum:
        raise ValueError(f"{option}: got {value}, expected an integer >= {minimum}")
    return value


def register(subparsers, settings: Settings = CORE) -> None:
    """Add the train, evaluate and compare commands (see `course_lib.cli`) over
    ``settings`` (the core's config class and presets by default)."""
    p = subparsers.add_parser(
        "train", help="run the learning loop (Algorithm 4) and write a run folder",
        description="Collect data, fit the model, plan with MPC, repeat (thesis 3.3). "
                    "Every RunConfig value is an option; the preset supplies the rest.")
    p.add_argument("--env", default=None, metavar="ID",
                   help=f"one of {trainable_env_ids()} (default course_lib/SafeCarGoal1-v0)")
    p.add_argument("--preset", default=None,
                   help=f"one of {sorted(settings.presets)} (default fast)")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="start from a saved run's config.json (or its folder) instead of a "
                        "preset, e.g. to run a committed study run again; options override it")
    p.add_argument("--out", default=None, help="run folder (default runs/ENV-PLANNER-sSEED)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out (after Ctrl-C or a kill); --iterations "
                        "may extend it")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--quiet", action="store_true", help="no line per episode")
    add_setting_options(p, settings)
    p.set_defaults(func=cmd_train, settings=settings)

    p = subparsers.add_parser("evaluate", help="evaluate a run's model on new episodes",
                              description="Run MPC with a run's latest (or chosen) model "
                                          "for new episodes; writes RUN/evaluation.json.")
    p.add_argument("run", help="run folder")
    p.add_argument("--episodes", default=None, help="episodes (default: the run's eval_episodes)")
    p.add_argument("--iteration", default=None, help="checkpoint to use (default: the latest)")
    p.add_argument("--seed", default=None, help="seed of the evaluation episodes")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_evaluate, settings=settings)

    p = subparsers.add_parser("compare", help="one figure of return and cost against env steps",
                              description="Draw return and cost against env steps for "
                                          "several run folders (MPC runs, the TRPO baseline).")
    p.add_argument("runs", nargs="+", help="run folders")
    p.add_argument("--out", required=True,
                   help="the figure file to write, e.g. compare.png (required: nothing is "
                        "written where it was not asked for)")
    p.add_argument("--labels", default=None, help="comma-separated labels, one per run")
    p.set_defaults(func=cmd_compare)


def add_setting_options(parser, settings: Settings) -> None:
    """One option per setting of ``settings.config_class`` (``--horizon N``, ...)."""
    cls = settings.config_class
    group = parser.add_argument_group("run settings (override the preset)")
    hints = _hints(cls)
    for name in _option_names(cls):
        group.add_argument("--" + name.replace("_", "-"), dest=name, default=None,
                           metavar=_metavar(hints[name]),
                           help=f"from the preset (thesis: {_default(cls, name)})")


def _metavar(hint: str) -> str:
    for key, meta in (("dict", "JSON"), ("tuple", "N,N,..."), ("bool", "BOOL"),
                      ("float", "X"), ("int", "N")):
        if key in hint:
            return meta
    return "TEXT"
