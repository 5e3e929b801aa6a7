"""A sweep's trials and steps as Ray tasks.

Each trial is one Ray task that makes (or continues) an ordinary run folder with
`course_lib.mpc.train`; Ray schedules the tasks over the CPUs it has (``resources.cpus``
each), retries one whose worker died, and holds a fork or a step back until the trials it
needs have returned (they are its arguments). Nothing here schedules: the run folder
makes a trial resumable, so a sweep stopped anywhere is continued by running it again.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import traceback
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

from course_lib.mpc.runfolder import atomic_write_json
from course_lib.sweep.spec import fork_order

PLAN = "sweep.json"  # the sweep's trials, written before the first one starts


def target(trial) -> int:
    """The iterations a trial runs to."""
    if trial.fork and "iterations" in trial.fork["settings"]:
        return trial.fork["settings"]["iterations"]
    return trial.config.loop.iterations


def finished(folder: Path, iterations: int) -> bool:
    try:
        done = json.loads((folder / "summary.json").read_text()).get("iteration", 0)
    except (OSError, ValueError):
        return False
    return done >= iterations


def write_plan(sweep) -> None:
    trials = [{"name": t.name, "key": t.key, "varied": t.varied, "seed": t.seed,
               "iterations": target(t)} for t in sweep.trials]
    atomic_write_json(sweep.out / PLAN, {"varied": sweep.varied, "trials": trials})


def start_ray(address: str | None = None, cpus: int | None = None) -> bool:
    """Join the Ray cluster at ``address`` (or ``RAY_ADDRESS``), or start a local Ray with
    ``cpus`` CPUs (default: every core). True when it started a local one."""
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # nothing leaves the machine
    address = address or os.environ.get("RAY_ADDRESS")
    quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
    if address:
        try:
            _reachable(address)
            ray.init(address=address, **quiet)
        except (OSError, RuntimeError, ValueError) as err:
            raise ValueError(f"--address: got {address!r}, expected the address of a "
                             f"running Ray cluster ({_line(err)})") from None
        return False
    ray.init(address="local", num_cpus=cpus or os.cpu_count(), include_dashboard=False,
             object_store_memory=100 * 2**20, **quiet)
    return True


def _reachable(address: str) -> None:
    """A ``host:port`` that nothing answers on fails now, not after Ray's long retries."""
    import socket

    host, _, port = address.rpartition(":")
    if "://" in address or not port.isdigit():
        return  # "auto", or Ray's client address: Ray checks it itself
    with socket.create_connection((host, int(port)), timeout=5):
        pass


def run(sweep, address: str | None = None, cpus: int | None = None,
        progress: bool = True, echo=None) -> list[dict]:
    """Run every unfinished trial of ``sweep`` and its steps on Ray; returns one status
    (``{"name", "ok", "error"}``) per trial and step, in the order they ended."""
    import ray
    from tqdm.auto import tqdm

    echo = echo or tqdm.write
    local = start_ray(address, cpus)  # before anything is written: it may fail
    try:
        sweep.out.mkdir(parents=True, exist_ok=True)
        write_plan(sweep)
        done = {t.name for t in sweep.trials if finished(sweep.out / t.name, target(t))}
        trial_task, total = ray.remote(run_trial), ray.cluster_resources().get("CPU", 1.0)
        step_task = ray.remote(run_step).options(num_cpus=sweep.cpus, max_retries=3)
        refs, pending = {}, []
        for t in fork_order(sweep.trials):
            if t.name in done:
                refs[t.name] = {"name": t.name, "ok": True, "error": None}
                continue
            deps = [refs[t.fork["from"]]] if t.fork else []
            task = trial_task.options(num_cpus=trial_cpus(sweep, t, total), max_retries=3)
            refs[t.name] = task.remote(t, str(sweep.out), sweep.config_class, sweep.forker,
                                       *deps)
            pending.append(refs[t.name])
        before = None
        for s in sweep.steps:  # in the file's order, one after another, like a script
            before = step_task.remote(s, os.getcwd(), *[refs[n] for n in s.needs],
                                      *([before] if before is not None else []))
            pending.append(before)
        statuses = []
        bar = tqdm(total=len(sweep.trials) + len(sweep.steps), initial=len(done),
                   desc="sweep", unit="run", disable=not progress)
        with bar:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                try:
                    status = ray.get(ready[0])
                except ray.exceptions.RayError as err:
                    status = {"name": "a task", "ok": False, "error": _line(err)}
                statuses.append(status)
                bar.update(1)
                if not status["ok"]:
                    echo(f"failed: {status['name']}: {status['error']}")
        return statuses
    finally:
        if local:
            ray.shutdown()


def trial_cpus(sweep, trial, total: float) -> float:
    """The CPUs a trial holds: the sweep's, or more where its config plans on more torch
    threads (two runs of two threads on two cores would each run at half speed), at most
    the ``total`` Ray has (so that it runs at all)."""
    return min(max(sweep.cpus, float(trial.config.threads or 1)), total)


def run_trial(trial, out: str, config_class, forker, *needs) -> dict:
    """Make or continue the trial's run folder (in a Ray worker); never raises."""
    failed = [n["name"] for n in needs if not n["ok"]]
    if failed:
        return {"name": trial.name, "ok": False, "error": f"not run: {failed[0]} failed"}
    folder = Path(out) / trial.name
    with open(Path(out) / f"{trial.name}.log", "a") as log:
        try:
            with redirect_stdout(log), redirect_stderr(log):
                _train(trial, folder, config_class, forker,
                       lambda line: print(line, file=log, flush=True))
            return {"name": trial.name, "ok": True, "error": None}
        except Exception as err:  # noqa: BLE001 - reported in the status, kept in the log
            traceback.print_exc(file=log)
            return {"name": trial.name, "ok": False,
                    "error": f"{_line(err)} (see {log.name})"}


def _train(trial, folder: Path, config_class, forker, log) -> None:
    from course_lib.mpc.loop import train

    iterations = target(trial)
    if finished(folder, iterations):
        return
    if (folder / "config.json").is_file():
        train(out=folder, resume=True, config_class=config_class, log=log,
              iterations=iterations, progress=False)
    elif trial.fork:
        from course_lib.sweep.spec import import_attr

        fork = trial.fork
        import_attr("forker", forker)(folder.parent / fork["from"], folder, fork["at"],
                                      refit=fork["refit"], config_class=config_class,
                                      **fork["settings"])
        train(out=folder, resume=True, config_class=config_class, log=log)
    elif trial.saved:  # a committed run made again from its own config
        config = config_class.from_dict(json.loads(Path(trial.saved).read_text()))
        train(config.replace(iterations=iterations, progress=False), out=folder, log=log)
    else:
        train(trial.config, out=folder, log=log)


def run_step(step, cwd: str, *needs) -> dict:
    """Run a step's command (in a Ray worker) unless a guard says it is done; never raises."""
    failed = [n["name"] for n in needs if not n["ok"] and n["name"] in step.needs]
    if failed:
        return {"name": step.label, "ok": False, "error": f"not run: {failed[0]} failed"}
    if step.only_if_exists and not Path(step.only_if_exists).exists():
        return {"name": step.label, "ok": True, "error": None}
    if step.skip_if_exists and _nonempty(step.skip_if_exists):
        return {"name": step.label, "ok": True, "error": None}
    if step.skip_if_contains:
        path, text = step.skip_if_contains
        if _nonempty(path) and text in Path(path).read_text():
            return {"name": step.label, "ok": True, "error": None}
    Path(step.log).parent.mkdir(parents=True, exist_ok=True)
    with open(step.log, "a") as log:
        print(f"$ python -m {step.label}", file=log, flush=True)
        code = subprocess.run([sys.executable, "-m", step.module, *step.args], cwd=cwd,
                              stdout=log, stderr=subprocess.STDOUT).returncode
    if code:
        return {"name": step.label, "ok": False, "error": f"exit code {code} (see {step.log})"}
    return {"name": step.label, "ok": True, "error": None}


def _nonempty(path: str) -> bool:
    p = Path(path)
    return p.is_file() and p.stat().st_size > 0


def _line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[-1] if text else ''}"
