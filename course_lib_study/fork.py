"""Forks of a run folder: the same run from one of its iterations on, with settings
changed, for paired comparisons (both runs share the data and models up to there).

::

    python -m course_lib_study fork runs/best --at 1 --out runs/best-h15 \\
        --iterations 2 --horizon 15
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from course_lib.models.checkpoint import checksum_path
from course_lib.mpc.loop import Session, folder_buffer
from course_lib.mpc.runfolder import RunFolder, atomic_write_json
from course_lib.validation import check_bool
from course_lib_study.config import StudyConfig
from course_lib_study.value import fit_value, value_features

# Settings a fork may not change: they shape the data already collected (the
# episode seeds come from ``seed``).
FORK_FIXED = ("env_id", "env_kwargs", "seed", "action_repeat", "obs_nearest",
              "max_episode_steps", "random_episodes", "random_hold", "replay_buffer",
              "buffer_capacity")
# ... and these shape the networks in the copied checkpoints: a fork may change them only
# with ``refit=True``, which fits a new model of the new shape on the copied data.
FORK_REFIT = ("hidden_sizes", "activation", "separate_reward", "separate_cost", "cost_head",
              "cost_input", "cost_features", "cost_rotations", "cost_lookahead",
              "ensemble_size")
# ... and these shape the pair networks (course_lib_study.pairs): a fork that changes them
# refits the pair networks of ``iteration`` on the copied data, as the loop would have.
PAIR_SETTINGS = ("pair_net", "pair_set_width", "pair_hidden_sizes", "pair_epochs",
                 "pair_pos_weight")


def refits_pairs(new: StudyConfig, old: StudyConfig) -> bool:
    """Whether ``new`` plans with pair networks that ``old``'s cannot stand in for: it
    uses pairs where ``old`` did not, or a setting of `PAIR_SETTINGS` differs."""
    return new.study.uses_pairs and (not old.study.uses_pairs or any(
        new.get(k) != old.get(k) for k in PAIR_SETTINGS))


def fork(source, out, iteration: int | None = None, *, refit: bool = False,
         config_class: type = StudyConfig, **overrides) -> Path:
    """A new run folder ``out`` that continues ``source`` from the end of ``iteration``
    (default: its latest checkpoint) with some settings changed, for a paired comparison:
    both runs share the data and models up to there, so what differs after it is the change.

    Iterations 1..``iteration`` (episodes, fits, checkpoints) are copied as they are;
    ``train(out=out, resume=True)`` then runs iterations ``iteration + 1 ..
    config.iterations`` under the new settings. ``overrides`` may change anything but
    `FORK_FIXED`, and `FORK_REFIT` only with ``refit=True``: then the model of
    ``iteration`` is replaced by a fresh one of the new shape, fitted on all the data
    through ``iteration`` (``epochs`` epochs, the loop's fit seed for that iteration), and
    that iteration's evaluation episodes, which the old model played, are left out, so
    resuming plays them again with the new model on the same episode seeds; the later
    fits warm-start from it as usual. When the new settings plan with a value past the
    horizon and the checkpoint has none (or one of another discount or features), one is
    fitted on the copied MPC episodes, as the loop would have after that iteration's fit;
    the same for the pair networks when the new settings plan with them and change
    `PAIR_SETTINGS` (or the source had none).
    ``out/fork.json`` records the source, the iteration, the changes and ``refit``. A fork
    with no changes continues exactly as resuming ``source`` would."""
    check_bool("refit", refit)
    src = RunFolder.open(source)
    config = src.config(config_class)
    unknown = sorted(set(overrides) - set(config.flat_names()))
    if unknown:
        raise ValueError(f"fork: {unknown} are not settings of {config_class.__name__}")
    bad = sorted(set(overrides) & set(FORK_FIXED))
    if bad:
        raise ValueError(f"fork: cannot change {bad}: they shape the data the fork copies; "
                         f"changeable are the loop's later rounds, the fits and the planner "
                         f"(and, with refit, the model's shape)")
    shape = sorted(k for k in set(overrides) & set(FORK_REFIT) if overrides[k] != config.get(k))
    if shape and not refit:
        raise ValueError(f"fork: changing {shape} needs refit=True (--refit): the copied "
                         f"checkpoints hold networks of the old shape; a refit fits a new "
                         f"model on the data through the fork's iteration")
    if iteration is None:
        latest = src.latest_checkpoint()
        if latest is None:
            raise ValueError(f"fork: {src.path} has no checkpoint yet (no iteration is done)")
        iteration = latest[0]
    if (isinstance(iteration, bool) or not isinstance(iteration, int) or iteration < 1
            or not src.checkpoint_path(iteration).exists()):
        done = sorted(int(p.stem[5:]) for p in (src.path / "checkpoints").glob("iter_*.pt"))
        raise ValueError(f"iteration: got {iteration!r}, expected one of the iterations "
                         f"{src.path} has a checkpoint of: {done}")
    if "iterations" not in overrides:
        overrides["iterations"] = max(config.loop.iterations, iteration)
    new = config.replace(**overrides)
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out}: not empty; a fork needs a new --out")
    # built under a temporary name and renamed into place: a kill leaves no half fork
    tmp = out.parent / f".{out.name}.fork-tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    folder = RunFolder.create(tmp, new)
    for it in src.iterations_started():
        if it > iteration:
            break
        # a refit model has not played the source's evaluation episodes of its iteration
        skip = shutil.ignore_patterns("eval_*") if refit and it == iteration else None
        shutil.copytree(src.path / "episodes" / f"iter_{it:03d}",
                        folder.path / "episodes" / f"iter_{it:03d}", ignore=skip)
    (folder.path / "checkpoints").mkdir(exist_ok=True)
    (folder.path / "curves").mkdir(exist_ok=True)
    for it in range(1, iteration + 1):
        shutil.copy2(src.checkpoint_path(it), folder.checkpoint_path(it))
        if os.path.exists(checksum_path(src.checkpoint_path(it))):
            shutil.copy2(checksum_path(src.checkpoint_path(it)),
                         checksum_path(folder.checkpoint_path(it)))
        for name in (f"fit_{it:03d}.json", f"value_{it:03d}.json"):
            if (src.path / "curves" / name).exists() and not (refit and it == iteration):
                shutil.copy2(src.path / "curves" / name, folder.path / "curves" / name)
    if refit:  # a fresh model of the new shape on the data through ``iteration``
        Session(folder, new, None).fit(iteration, fresh=True)
    if new.study.uses_value:
        model = new.load_model(folder.checkpoint_path(iteration))
        features = value_features(new)
        wanted = (new.study.value_discount, None if features is None else tuple(features))
        if model.value is None or (model.value.discount, model.value.features) != wanted:
            buffer = folder_buffer(folder, model.state_dim, model.action_dim,
                                   capacity=new.loop.buffer_capacity)
            model.value, scores = fit_value(buffer.arrays(), model.state_dim,
                                            new.study.value_discount,
                                            seed=new.seed * 1000 + iteration,
                                            device=model.device, features=features)
            if scores is not None:
                model.save(folder.checkpoint_path(iteration))
                atomic_write_json(folder.path / "curves" / f"value_{iteration:03d}.json",
                                  scores)
    # (a refit's fit has fitted them already, through the config's after_fit)
    if not refit and refits_pairs(new, config):
        from course_lib_study.pairs import fit_into as fit_pairs

        model = new.load_model(folder.checkpoint_path(iteration))
        buffer = folder_buffer(folder, model.state_dim, model.action_dim,
                               capacity=new.loop.buffer_capacity)
        fit_pairs(new, model, buffer, iteration, folder, new.make_env())
        model.save(folder.checkpoint_path(iteration))
    Session(folder, new, None)  # reads and checks every copied file before the fork exists
    folder.write_progress(folder.rows())
    atomic_write_json(folder.path / "fork.json",
                      {"source": str(src.path), "iteration": iteration,
                       "changes": {k: new.get(k) for k in new.flat_names()
                                   if new.get(k) != config.get(k)},
                       **({"refit": True} if refit else {})})
    os.replace(tmp, out)
    return out


def cmd_fork(args) -> int:
    from course_lib.commands import train as core
    from course_lib.mpc.loop import train
    from course_lib_study.cli import SETTINGS

    if args.env is not None:
        raise ValueError("--env: a fork keeps the env of its source; drop --env")
    overrides = core.given_settings(args, SETTINGS)
    at = None if args.at is None else core.parse_int("--at", args.at, 1)
    fork(args.source, args.out, at, refit=args.refit, **overrides)
    train(out=args.out, resume=True, config_class=StudyConfig, **core.quiet_overrides(args))
    return 0


def register(subparsers) -> None:
    from course_lib.commands import train as core
    from course_lib_study.cli import SETTINGS

    p = subparsers.add_parser(
        "fork", help="a copy of a run up to one iteration, then on with settings changed",
        description="Start OUT as a copy of run SOURCE up to iteration --at, then go on "
                    "with the settings given here changed (a paired comparison).")
    p.add_argument("source", help="run folder to fork")
    p.add_argument("--out", required=True, help="the new run folder")
    p.add_argument("--env", default=None,
                   help="refused: a fork keeps its source's env (the data it copies)")
    p.add_argument("--at", default=None, metavar="N",
                   help="the iteration to fork after (default: the latest)")
    p.add_argument("--refit", action="store_true",
                   help="refit iteration N's model in the new shape (needed to change e.g. "
                        "--ensemble-size), then replay its evaluation")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--quiet", action="store_true", help="no line per episode")
    core.add_setting_options(p, SETTINGS)
    p.set_defaults(func=cmd_fork)
