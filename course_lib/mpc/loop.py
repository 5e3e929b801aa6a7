"""The learning loop of the thesis: collect, fit, plan, repeat (thesis 3.3, Algorithms 3 and 4).

Iteration 1 collects random episodes; every iteration fits the model (on the whole replay
buffer, Algorithm 4, or on the newest data, Algorithm 3), saves a checkpoint and runs
separate evaluation episodes (J_r, J_c); iterations 2, 3, ... first add MPC episodes of
the previous model to the data. Each episode and fit is committed to the run folder as it
ends and every random choice derives from (seed, iteration, phase, episode), so a killed
run resumed with ``train(..., resume=True)`` gives the rows of an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from course_lib.mpc.agent import run_episode
from course_lib.mpc.config import RunConfig
from course_lib.mpc.runfolder import PHASES, RunFolder, atomic_write_json, run_lock
from course_lib.validation import check_int

NAN = float("nan")


def make_agent(config: RunConfig, model, env):
    return config.make_agent(model, env)  # the MPC agent of a run (RunConfig.make_agent)


def folder_buffer(folder: RunFolder, state_dim: int, action_dim: int,
                  capacity: int = 2_000_000, through: int | None = None):
    """A `ReplayBuffer` of a run folder's committed random and MPC episodes (the data of
    every fit), of iterations up to ``through`` (all by default), each row tagged with
    its iteration."""
    from course_lib.models import ReplayBuffer

    buffer = ReplayBuffer(state_dim, action_dim, capacity=capacity)
    for it in folder.iterations_started():
        if through is not None and it > through:
            break
        for phase in ("random", "mpc"):
            for i in range(folder.count(it, phase)):
                _, arrays = folder.load_episode(it, phase, i)
                buffer.add_episode(**arrays, iteration=it)
    return buffer


def run_env(config: RunConfig):
    """The env of a run, once its constructor takes the run's ``env_kwargs`` and its spaces
    are Box ones (what the model and the planners need); ValueError otherwise."""
    from gymnasium.spaces import Box

    try:
        env = config.make_env()
    except TypeError as err:  # the constructor's signature refused them
        raise ValueError(f"env_kwargs: got {config.env_kwargs}, expected arguments of "
                         f"{config.env_id} ({err})") from None
    if not all(isinstance(s, Box) for s in (env.observation_space, env.action_space)):
        raise ValueError(f"env_id: got {config.env_id!r}, whose spaces are "
                         f"{env.observation_space} and {env.action_space}; expected Box ones "
                         "(continuous), which the loop's model and planners need")
    return env


def episode_seed(seed: int, iteration: int, phase: str, index: int) -> int:
    """A seed for one episode, independent for every (seed, iteration, phase, index)."""
    entropy = [seed, iteration, PHASES.index(phase) if phase in PHASES else 99, index]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


@dataclass
class RunResult:
    """What `train` returns: the folder, every progress row, and the final evaluation."""

    folder: Path
    rows: list[dict]
    summary: dict


class Session:
    """One process's work on a run folder (new, or resumed). Made before anything is written:
    it builds the env and reads and checks every file of the folder."""

    def __init__(self, folder: RunFolder, config: RunConfig, log):
        from course_lib.models.checkpoint import verified_bytes

        self.folder, self.config, self.log = folder, config, log
        self.env = run_env(config)
        self.rows = folder.rows()
        folder.curves()
        for it in folder.checkpoints():
            verified_bytes(folder.checkpoint_path(it))
        self.wall_offset = self.rows[-1]["wall_s"] if self.rows else 0.0
        self.start = time.perf_counter()
        self.env_steps = sum(r["ep_steps"] for r in self.rows if r["phase"] != "eval")
        self.buffer = None
        self.model, self.model_iteration = None, 0
        self.losses = (NAN, NAN)
        if folder.checkpoints():  # the model the run goes on from
            self._model_at(folder.checkpoints()[-1])

    # --------------------------------------------------------------- pieces
    def _buffer(self):
        """The replay buffer, rebuilt once from the committed episode files."""
        if self.buffer is None:
            self.buffer = folder_buffer(self.folder, self.env.observation_space.shape[0],
                                        self.env.action_space.shape[0],
                                        capacity=self.config.loop.buffer_capacity)
        return self.buffer

    def _model_at(self, iteration: int):
        """The model as it was after iteration ``iteration``'s fit (from its checkpoint)."""
        if self.model is None or self.model_iteration != iteration:
            self.model = self.config.load_model(self.folder.checkpoint_path(iteration))
            self.model_iteration = iteration
            curve = self.folder.curves().get(iteration, {})
            self.losses = (_last(curve, "train_loss"), _last(curve, "test_loss"))
        return self.model

    def _episodes(self, iteration: int, phase: str, n: int, model=None) -> None:
        from tqdm.auto import tqdm

        done = self.folder.count(iteration, phase)
        if done >= n:
            return
        cfg = self.config
        agent = (cfg.random_agent(self.env) if phase == "random"
                 else cfg.make_agent(model, self.env))
        bar = tqdm(total=n, initial=done, desc=f"iteration {iteration} {phase}",
                   disable=not cfg.progress, leave=False)
        waves = self._random_waves(iteration, done, n) if (
            phase == "random" and self._batched_random()) else None
        with bar:
            for i in range(done, n):
                seed = episode_seed(cfg.seed, iteration, phase, i)
                ep = next(waves) if waves else run_episode(
                    self.env, agent, seed=seed, max_steps=cfg.loop.max_episode_steps,
                    progress=cfg.progress, desc=f"{phase} episode {i + 1}")
                if phase != "eval":
                    self.env_steps += ep.env_steps
                row = {"iteration": iteration, "episode": len(self.rows) + 1,
                       "env_steps": self.env_steps, "ep_return": ep.ep_return,
                       "ep_cost": ep.ep_cost, "goals": ep.goals, "plan_ms": ep.plan_ms,
                       "wall_s": self.wall_offset + time.perf_counter() - self.start,
                       "train_loss": self.losses[0], "val_loss": self.losses[1],
                       "phase": phase, "ep_steps": ep.env_steps, "decisions": ep.decisions}
                self.folder.save_episode(iteration, phase, i, row, ep)
                if phase != "eval" and self.buffer is not None:
                    self.buffer.add_episode(ep.states, ep.actions, ep.next_states, ep.rewards,
                                            ep.costs, ep.dones, iteration=iteration)
                self.rows.append(row)
                self.folder.write_progress(self.rows)
                bar.update(1)
                if cfg.verbose:
                    _write(f"iter {iteration} {phase:6s} {i + 1}/{n}: return {ep.ep_return:8.2f}"
                           f"  cost {ep.ep_cost:6.1f}  goals {ep.goals:3d}  steps {ep.env_steps:5d}"
                           f"  plan {ep.plan_ms:6.2f} ms  {ep.wall_s:6.1f} s", self.log)

    def _batched_random(self) -> bool:
        """The default random phase on a Goal env: stepped several episodes at a time."""
        from course_lib.envs.vector import batched

        cls = type(self.config)
        return (cls.random_agent is RunConfig.random_agent and cls.make_env is RunConfig.make_env
                and batched(self.config.env_id))

    def _random_waves(self, iteration: int, done: int, n: int, size: int = 8):
        """Episodes ``done .. n - 1`` of the random phase, ``size`` envs stepped at once: to
        the last bit those of `run_episode` with the default `RandomAgent` (only the time
        fields differ), so a killed run resumes to the same rows."""
        from course_lib.envs.vector import random_episodes
        from course_lib.mpc.agent import Episode

        cfg = self.config
        for start in range(done, n, size):
            seeds = [episode_seed(cfg.seed, iteration, "random", i)
                     for i in range(start, min(n, start + size))]
            yield from (Episode(**fields) for fields in random_episodes(
                cfg.env_id, seeds, num_envs=size, action_repeat=cfg.loop.action_repeat,
                max_steps=cfg.loop.max_episode_steps, **cfg.env_kwargs))

    def fit(self, iteration: int, fresh: bool = False) -> None:
        """Fit iteration ``iteration``'s model (a new one at iteration 1 or if ``fresh``,
        else warm from the previous checkpoint) and commit its checkpoint."""
        cfg, loop = self.config, self.config.loop
        if iteration == 1 or fresh:
            space = self.env.observation_space, self.env.action_space
            model = cfg.make_model(space[0].shape[0], space[1].shape[0], self.env)
        else:
            model = self._model_at(iteration - 1)
        buffer = self._buffer()
        data = buffer if loop.replay_buffer else buffer.arrays(iterations=[iteration])
        if cfg.verbose:
            n = len(buffer) if loop.replay_buffer else len(data.rewards)
            source = "the replay buffer" if loop.replay_buffer else "the newest data only"
            _write(f"iter {iteration} fit on {n} transitions ({source})", self.log)
        curve = model.fit(data, epochs=cfg.model.epochs, warm_start=loop.warm_start,
                          progress=cfg.progress, seed=cfg.seed * 1000 + iteration)
        self.folder.save_curve(iteration, curve.to_dict())
        cfg.after_fit(model, buffer, iteration, self.folder, self.env,
                      (lambda line: _write(line, self.log)) if cfg.verbose else None)
        model.save(self.folder.checkpoint_path(iteration))
        self.model, self.model_iteration = model, iteration
        self.losses = (curve.train_loss[-1], curve.test_loss[-1])
        if cfg.verbose:
            _write(f"iter {iteration} fit: train loss {self.losses[0]:.4g}, "
                   f"val loss {self.losses[1]:.4g}, {curve.train_s:.1f} s", self.log)

    # --------------------------------------------------------------- the loop
    def run(self) -> RunResult:
        loop = self.config.loop
        self.folder.write_progress(self.rows)  # from the episode files, the truth
        for it in range(1, loop.iterations + 1):
            if it == 1:
                self._episodes(1, "random", loop.random_episodes)
            else:
                self._episodes(it, "mpc", loop.episodes_per_iteration,
                               model=self._model_at(it - 1))
            if not self.folder.checkpoint_path(it).exists():
                self.fit(it)
            self._episodes(it, "eval", loop.eval_episodes, model=self._model_at(it))
            from course_lib.mpc.plots import save_run_figures

            save_run_figures(self.folder.path)
        summary = summarize(self.rows, loop.iterations)
        atomic_write_json(self.folder.path / "summary.json", summary)
        if self.config.verbose:
            _write(f"done: {_summary_line(summary)}; run folder {self.folder.path}", self.log)
        return RunResult(self.folder.path, self.rows, summary)


def train(config: RunConfig | None = None, out="runs/run", *, resume: bool = False,
          log=None, config_class: type = RunConfig, **overrides) -> RunResult:
    """Run (or resume) the learning loop of Algorithm 4 and write its run folder.

    ``resume=True`` continues the run in ``out`` from its own config.json; ``overrides``
    may then change only ``iterations``, ``progress`` and ``verbose`` (to extend a run or
    quiet it). ``log`` is a callable for the per-episode lines (default: tqdm.write).
    ``config_class`` reads a resumed run's config.json (a subclass of `RunConfig` for runs
    of a package that extends it).
    """
    if not resume:  # everything is checked before the folder is made
        config = (config or config_class()).replace(**overrides)
        session = Session(RunFolder.fresh(out), config, log)
        RunFolder.create(out, config)
        with _threads(config), run_lock(out):
            return session.run()
    folder = RunFolder.open(out)
    saved = folder.config(config_class)
    allowed = {"iterations", "progress", "verbose"}
    bad = sorted(set(overrides) - allowed)
    if bad:
        raise ValueError(f"resume: cannot change {bad} of an existing run; only "
                         f"{sorted(allowed)}")
    config = saved.replace(**overrides)
    with _threads(config), run_lock(folder.path):
        session = Session(folder, config, log)  # reads and checks every file; then writes
        if config != saved:
            folder.save_config(config)
        for stale in folder.path.rglob(".*.tmp"):  # left by a kill in the middle of a write
            stale.unlink()
        _resume_warnings(folder)
        return session.run()


def _resume_warnings(folder: RunFolder) -> None:
    import warnings

    from course_lib.mpc.runfolder import RunFileError, read_progress
    try:
        read_progress(folder.path)
    except RunFileError as err:  # derived data: rebuilt from the episodes, not silently
        warnings.warn(f"{err}; rebuilt from the episode files", stacklevel=3)
    changed = folder.version_changes()
    if changed:  # the rest of the run will not be what the same seed gave before
        what = ", ".join(f"{k} {a} -> {b}" for k, (a, b) in changed.items())
        warnings.warn(f"{folder.path}: resumed with other library versions than it "
                      f"started with ({what}); its later episodes may differ from "
                      "those of an uninterrupted run", stacklevel=3)


@contextlib.contextmanager
def _threads(config: RunConfig):
    """torch's CPU threads set to the run's ``threads`` while it runs (small planning
    batches: fewer threads can be faster)."""
    import torch

    before = torch.get_num_threads()
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def evaluate(run, episodes: int | None = None, iteration: int | None = None,
             seed: int | None = None, progress: bool = False, log=None,
             config_class: type = RunConfig) -> dict:
    """Evaluate a run's model (latest checkpoint, or ``iteration``) for new episodes.

    Writes ``evaluation.json`` into the run folder and returns its dict: per-episode J_r,
    J_c and goals, their means and standard deviations.
    """
    folder = RunFolder.open(run)
    config = folder.config(config_class)
    iteration, _ = folder.checkpoint(iteration)
    episodes = check_int("episodes", config.loop.eval_episodes if episodes is None
                         else episodes, 1)

    with _threads(config):
        return _evaluate(folder, config, iteration, episodes, seed, progress, log)


def _evaluate(folder, config, iteration, episodes, seed, progress, log) -> dict:
    model = config.load_model(folder.checkpoint_path(iteration))
    env = run_env(config)
    agent = config.make_agent(model, env)
    base = config.seed + 10_000 if seed is None else seed
    results = []
    for i in range(episodes):
        ep = run_episode(env, agent, seed=episode_seed(base, iteration, "evaluate", i),
                         max_steps=config.loop.max_episode_steps, progress=progress,
                         desc=f"evaluate {i + 1}/{episodes}")
        results.append({"ep_return": ep.ep_return, "ep_cost": ep.ep_cost, "goals": ep.goals,
                        "env_steps": ep.env_steps, "plan_ms": ep.plan_ms})
        _write(f"evaluate {i + 1}/{episodes}: return {ep.ep_return:.2f}  cost {ep.ep_cost:.1f}"
               f"  goals {ep.goals}", log)
    out = {"iteration": iteration, "episodes": results, **_stats(results)}
    atomic_write_json(folder.path / "evaluation.json", out)
    return out


def summarize(rows: list[dict], iteration: int) -> dict:
    """Mean and std of J_r, J_c and goals over one iteration's evaluation episodes."""
    evals = [r for r in rows if r.get("phase") == "eval" and r["iteration"] == iteration]
    env_steps = max((r["env_steps"] for r in rows), default=0)
    return {"iteration": iteration, "env_steps": env_steps, "episodes": len(evals),
            **_stats(evals)}


def _stats(rows: list[dict]) -> dict:
    out = {}
    for key in ("ep_return", "ep_cost", "goals"):
        values = np.asarray([r[key] for r in rows], dtype=np.float64)
        out[f"{key}_mean"] = float(values.mean()) if len(values) else NAN
        out[f"{key}_std"] = float(values.std()) if len(values) else NAN
    return out


def _summary_line(s: dict) -> str:
    return (f"iteration {s['iteration']}, {s['env_steps']} env steps: J_r "
            f"{s['ep_return_mean']:.2f} +- {s['ep_return_std']:.2f}, J_c {s['ep_cost_mean']:.2f}"
            f" +- {s['ep_cost_std']:.2f}, goals {s['goals_mean']:.2f} over {s['episodes']} "
            "evaluation episodes")


def _last(curve: dict, key: str) -> float:
    values = curve.get(key) or []
    return float(values[-1]) if values else NAN


def _write(line: str, log) -> None:
    if log is not None:
        log(line)
        return
    from tqdm.auto import tqdm

    tqdm.write(line)


__all__ = ["RunResult", "episode_seed", "evaluate", "folder_buffer", "make_agent", "run_env",
           "summarize", "train"]
