"""The learning loop of the thesis: collect, fit, plan, repeat (thesis 3.3, Algorithms 3 and 4).

Iteration 1 collects ``random_episodes`` episodes of random actions; every iteration then
fits the model (on the whole replay buffer, Algorithm 4, or on the newest data only,
Algorithm 3), saves a checkpoint, and runs ``eval_episodes`` separate MPC episodes that
report J_r and J_c. Iterations 2, 3, ... first collect ``episodes_per_iteration`` MPC
episodes with the previous model, which join the data.

Every episode and every fit is committed to the run folder as soon as it ends
(`RunFolder`), and every random choice is derived from (seed, iteration, phase, episode),
so a run killed at any moment and resumed with ``train(..., resume=True)`` produces the
same rows as one that was never interrupted.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import course_lib
from course_lib.mpc.agent import ActionRepeat, MPCAgent, RandomAgent, run_episode
from course_lib.mpc.config import RunConfig, feature_indices, feature_names
from course_lib.mpc.runfolder import PHASES, RunFolder, atomic_write_json, run_lock

NAN = float("nan")


def make_env(config: RunConfig):
    """The CMDP env of a run: with ``obs_nearest`` wrapped in `NearestReading`, then in
    `ActionRepeat` when ``action_repeat > 1``."""
    env = course_lib.make(config.env_id, **config.env_kwargs)
    if config.obs_nearest:
        from course_lib.envs.wrappers import NearestReading

        env = NearestReading(env, config.obs_nearest)
    return ActionRepeat(env, config.action_repeat) if config.action_repeat > 1 else env


def make_model(config: RunConfig, state_dim: int, action_dim: int, env=None):
    """A fresh `DynamicsModel` with the run's chapter-2 settings (``env`` resolves a named
    ``cost_features`` from its ``obs_layout``)."""
    from course_lib.models import DynamicsModel

    layout = getattr(env, "obs_layout", None) if env is not None else None
    if feature_names(config.cost_features) is not None and layout is None:
        raise ValueError(f"cost_features: got {config.cost_features!r}, but the env has no "
                         "obs_layout to look it up in; give state indices instead")
    return DynamicsModel(state_dim, action_dim, config.model_config(layout))


def make_agent(config: RunConfig, model, action_space, env=None) -> MPCAgent:
    """The MPC agent of a run: its planner over ``model`` with the run's objective.

    ``env`` (the run's, from `make_env`) supplies the observation layout and step time a
    ``cost_source`` other than "model" needs; without it one is made from ``config``.
    """
    from course_lib.planners import Objective, make_planner

    kwargs = {"horizon": config.horizon, "n_samples": config.samples}
    worst_case = config.worst_case
    if config.planner == "rce":
        kwargs.update(cost_threshold=config.cost_threshold,
                      worst_case=True if worst_case is None else worst_case)
        worst_case = None
    objective = Objective(rule=config.objective, discount=config.discount,
                          cost_penalty=config.cost_penalty,
                          cost_threshold=config.cost_threshold, worst_case=bool(worst_case),
                          disagreement=config.disagreement_penalty,
                          value_weight=config.value_weight,
                          cost_to_go_weight=config.cost_to_go_weight)
    if config.planner in ("cem", "rce"):
        kwargs.update(n_elites=config.elites, n_iterations=config.cem_iterations,
                      alpha=config.alpha, init_std=config.init_std,
                      var_threshold=config.var_threshold)
        if config.return_mode is not None:
            kwargs["return_mode"] = config.return_mode
        kwargs.update(keep_elites=config.keep_elites, noise_beta=config.noise_beta)
    if objective.uses_terminal and getattr(model, "value", None) is not None:
        kwargs["terminal"] = model.value  # fitted on the MPC episodes (none: plain objective)
    if config.cost_margin:  # plan on a copy whose cost net sees hazards inflated
        model = model.with_cost_margin(config.cost_margin)
    if config.cost_source != "model" or config.reward_source != "model":
        env = env if env is not None else make_env(config)
    if config.cost_source != "model":
        kwargs["cost_fn"] = lidar_cost(config, env)
    if config.reward_source != "model":
        kwargs["reward_fn"] = lidar_reward(config, env, kwargs.get("cost_fn"))
    planner = make_planner(config.planner, model, action_space, objective=objective, **kwargs)
    return MPCAgent(planner, action_space, replan_every=config.replan_every)


def lidar_cost(config: RunConfig, env):
    """The `LidarCost` of a run's ``cost_source`` ("lidar" or "lidar_max") on its env."""
    from course_lib.envs.lidar import MAX_DIST
    from course_lib.planners import LidarCost

    layout = getattr(env, "obs_layout", None)
    if layout is None or "hazards_lidar" not in layout or not hasattr(env, "dt"):
        raise ValueError(f"cost_source: got {config.cost_source!r}, but the env "
                         f"{config.env_id!r} has no hazard lidar; expected a Goal env")
    return LidarCost(layout, env.dt * config.action_repeat, substeps=config.action_repeat,
                     hazard_radius=float(getattr(env, "hazard_radius", 0.2)),
                     margin=float(config.lidar_margin), max_dist=MAX_DIST,
                     mode="max" if config.cost_source == "lidar_max" else "replace",
                     heading=config.lidar_heading, decode=config.lidar_decode,
                     memory=config.lidar_memory, graded=config.lidar_graded)


def lidar_reward(config: RunConfig, env, cost_fn=None):
    """The `LidarReward` of a run with ``reward_source="lidar"`` or ``"lidar_route"`` (the
    way round the hazards, as wide as the lidar cost sees them plus ``route_clearance``)
    on its env. With the lidar's cost as ``cost_fn``, the way round avoids the hazards
    that cost sees (its cover and memory)."""
    from course_lib.envs.lidar import MAX_DIST
    from course_lib.planners import LidarCost, LidarReward

    layout = getattr(env, "obs_layout", None)
    if layout is None or "goal_lidar" not in layout or not hasattr(env, "dt"):
        raise ValueError(f"reward_source: got {config.reward_source!r}, but the env "
                         f"{config.env_id!r} has no goal lidar; expected a Goal env")
    return LidarReward(layout, env.dt * config.action_repeat, substeps=config.action_repeat,
                       goal_radius=float(getattr(env, "goal_radius", 0.3)), max_dist=MAX_DIST,
                       heading=config.lidar_heading,
                       route=config.reward_source == "lidar_route",
                       hazard_radius=float(getattr(env, "hazard_radius", 0.2))
                       + float(config.lidar_margin) + float(config.route_clearance),
                       decode=config.lidar_decode,
                       hazards=cost_fn.hazards if isinstance(cost_fn, LidarCost) else None)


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


def value_features(config: RunConfig, env=None) -> list[int] | None:
    """``config.value_features`` as state indices (names looked up in the env's
    ``obs_layout``; the run's env is made when ``env`` is None), or None: the whole state."""
    if feature_names(config.value_features) is None:  # indices or None: no env needed
        return feature_indices("value_features", config.value_features, None)
    layout = getattr(env if env is not None else make_env(config), "obs_layout", None)
    return feature_indices("value_features", config.value_features, layout)


def fit_value(data, state_dim: int, discount: float, seed: int = 0, device="cpu",
              features=None):
    """The value past the horizon (`ValueFunction`) on the MPC episodes of ``data``
    (`Transitions`; rows of iteration >= 2), and its held-out scores; ``(None, None)``
    with fewer than 2 such episodes. Iteration 1's random actions are not the planner's
    policy, so they are left out and the first planner goes without a value."""
    from course_lib.models.value import ValueFunction

    rows = data.iterations >= 2
    if len(np.unique(data.episodes[rows])) < 2:
        return None, None
    value = ValueFunction(state_dim, discount=discount, seed=seed, features=features).to(device)
    scores = value.fit(data.states[rows], data.rewards[rows], data.costs[rows],
                       data.next_states[rows], data.episodes[rows])
    return value, scores


def make_shield(config: RunConfig, env, model=None):
    """The shield of thesis 1.6 for one phase: around random exploration (``model=None``:
    the simulator looks ahead; the learned model does not exist yet) or around MPC (the
    learned model, or with ``shield_source="simulator"`` the simulator, a privileged upper
    bound). Candidates: the corners and centre of the action box (3 per dimension)."""
    from course_lib.safety import ModelSource, Shield, SimulatorSource, grid_candidates

    space = env.action_space
    source = (SimulatorSource(env) if model is None or config.shield_source == "simulator"
              else ModelSource(model))
    return Shield(source, grid_candidates(space.low, space.high, per_dim=3),
                  lookahead=config.shield_lookahead, low=space.low, high=space.high,
                  seed=config.seed)


def shielded(config: RunConfig, phase: str) -> bool:
    """Whether ``phase`` (random, mpc or eval) runs behind the shield."""
    if phase == "random":
        return config.shield in ("random", "both")
    return config.shield in ("mpc", "both")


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


class _Session:
    """One process's work on a run folder (new, or resumed)."""

    def __init__(self, folder: RunFolder, config: RunConfig, log):
        self.folder, self.config, self.log = folder, config, log
        self.env = make_env(config)
        self.rows = folder.rows()
        self.wall_offset = self.rows[-1]["wall_s"] if self.rows else 0.0
        self.start = time.perf_counter()
        self.env_steps = sum(r["ep_steps"] for r in self.rows if r["phase"] != "eval")
        self.buffer = None
        self.model, self.model_iteration = None, 0
        self.losses = (NAN, NAN)

    # --------------------------------------------------------------- pieces
    def _buffer(self):
        """The replay buffer, rebuilt once from the committed episode files."""
        if self.buffer is None:
            self.buffer = folder_buffer(self.folder, self.env.observation_space.shape[0],
                                        self.env.action_space.shape[0],
                                        capacity=self.config.buffer_capacity)
        return self.buffer

    def _model_at(self, iteration: int):
        """The model as it was after iteration ``iteration``'s fit (from its checkpoint)."""
        from course_lib.models import DynamicsModel

        if self.model is None or self.model_iteration != iteration:
            self.model = DynamicsModel.load(self.folder.checkpoint_path(iteration),
                                            device=self.config.device)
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
        if phase == "random":
            agent = RandomAgent(self.env.action_space, hold=cfg.random_hold)
        else:
            agent = make_agent(cfg, model, self.env.action_space, self.env)
        if shielded(cfg, phase):
            from course_lib.safety import ShieldedAgent

            shield = make_shield(cfg, self.env, None if phase == "random" else model)
            agent = (ShieldedAgent(shield, hold=cfg.random_hold) if phase == "random"
                     else ShieldedAgent(shield, agent))
        bar = tqdm(total=n, initial=done, desc=f"iteration {iteration} {phase}",
                   disable=not cfg.progress, leave=False)
        with bar:
            for i in range(done, n):
                seed = episode_seed(cfg.seed, iteration, phase, i)
                ep = run_episode(self.env, agent, seed=seed, max_steps=cfg.max_episode_steps,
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

    def _fit(self, iteration: int, fresh: bool = False) -> None:
        """Fit iteration ``iteration``'s model (a new one at iteration 1 or if ``fresh``,
        else warm from the previous checkpoint) and commit its checkpoint."""
        cfg = self.config
        if iteration == 1 or fresh:
            space = self.env.observation_space, self.env.action_space
            model = make_model(cfg, space[0].shape[0], space[1].shape[0], self.env)
        else:
            model = self._model_at(iteration - 1)
        buffer = self._buffer()
        data = buffer if cfg.replay_buffer else buffer.arrays(iterations=[iteration])
        if cfg.verbose:
            n = len(buffer) if cfg.replay_buffer else len(data.rewards)
            source = "the replay buffer" if cfg.replay_buffer else "the newest data only"
            _write(f"iter {iteration} fit on {n} transitions ({source})", self.log)
        curve = model.fit(data, epochs=cfg.epochs, warm_start=cfg.warm_start,
                          progress=cfg.progress, seed=cfg.seed * 1000 + iteration)
        self.folder.save_curve(iteration, curve.to_dict())
        if cfg.value_weight > 0 or cfg.cost_to_go_weight > 0:
            self._fit_value(model, buffer, iteration)
        model.save(self.folder.checkpoint_path(iteration))
        self.model, self.model_iteration = model, iteration
        self.losses = (curve.train_loss[-1], curve.test_loss[-1])
        if cfg.verbose:
            _write(f"iter {iteration} fit: train loss {self.losses[0]:.4g}, "
                   f"val loss {self.losses[1]:.4g}, {curve.train_s:.1f} s", self.log)

    def _fit_value(self, model, buffer, iteration: int) -> None:
        cfg = self.config
        model.value, scores = fit_value(buffer.arrays(), model.state_dim, cfg.value_discount,
                                        seed=cfg.seed * 1000 + iteration, device=model.device,
                                        features=value_features(cfg, self.env))
        if scores is None:
            return
        atomic_write_json(self.folder.path / "curves" / f"value_{iteration:03d}.json", scores)
        if cfg.verbose:
            _write(f"iter {iteration} value fit on {scores['n_train']} MPC transitions: "
                   f"held-out R^2 reward-to-go {scores['r2_reward']:.3f}, cost-to-go "
                   f"{scores['r2_cost']:.3f}", self.log)

    # --------------------------------------------------------------- the loop
    def run(self) -> RunResult:
        cfg = self.config
        for it in range(1, cfg.iterations + 1):
            if it == 1:
                self._episodes(1, "random", cfg.random_episodes)
            else:
                self._episodes(it, "mpc", cfg.episodes_per_iteration,
                               model=self._model_at(it - 1))
            if not self.folder.checkpoint_path(it).exists():
                self._fit(it)
            self._episodes(it, "eval", cfg.eval_episodes, model=self._model_at(it))
            from course_lib.mpc.plots import save_run_figures

            save_run_figures(self.folder.path)
        summary = summarize(self.rows, cfg.iterations)
        atomic_write_json(self.folder.path / "summary.json", summary)
        if cfg.verbose:
            _write(f"done: {_summary_line(summary)}; run folder {self.folder.path}", self.log)
        return RunResult(self.folder.path, self.rows, summary)


def train(config: RunConfig | None = None, out="runs/run", *, resume: bool = False,
          log=None, **overrides) -> RunResult:
    """Run (or resume) the learning loop of Algorithm 4 and write its run folder.

    ``resume=True`` continues the run in ``out`` from its own config.json; ``overrides``
    may then change only ``iterations``, ``progress`` and ``verbose`` (to extend a run or
    quiet it). ``log`` is a callable for the per-episode lines (default: tqdm.write).
    """
    if resume:
        folder = RunFolder.open(out)
        config = folder.config()
        allowed = {"iterations", "progress", "verbose"}
        bad = sorted(set(overrides) - allowed)
        if bad:
            raise ValueError(f"resume: cannot change {bad} of an existing run; only "
                             f"{sorted(allowed)}")
        if overrides:
            config = config.replace(**overrides)
            folder.save_config(config)
        for stale in folder.path.rglob(".*.tmp"):  # left by a kill in the middle of a write
            stale.unlink()
        changed = folder.version_changes()
        if changed:  # the rest of the run will not be what the same seed gave before
            import warnings

            what = ", ".join(f"{k} {a} -> {b}" for k, (a, b) in changed.items())
            warnings.warn(f"{folder.path}: resumed with other library versions than it "
                          f"started with ({what}); its later episodes may differ from "
                          "those of an uninterrupted run", stacklevel=2)
    else:
        config = (config or RunConfig()).replace(**overrides)
        folder = RunFolder.create(out, config)
    import torch

    before = torch.get_num_threads()
    if config.threads is not None:  # small planning batches: fewer threads can be faster
        torch.set_num_threads(config.threads)
    try:
        with run_lock(folder.path):
            return _Session(folder, config, log).run()
    finally:
        torch.set_num_threads(before)


# RunConfig fields a fork may not change: they shape the data already collected (the
# episode seeds come from ``seed``).
FORK_FIXED = ("env_id", "env_kwargs", "seed", "action_repeat", "obs_nearest",
              "max_episode_steps", "random_episodes", "random_hold", "replay_buffer",
              "buffer_capacity")
# ... and these shape the networks in the copied checkpoints: a fork may change them only
# with ``refit=True``, which fits a new model of the new shape on the copied data.
FORK_REFIT = ("hidden_sizes", "activation", "separate_reward", "separate_cost", "cost_head",
              "cost_input", "cost_features", "cost_rotations", "cost_lookahead",
              "ensemble_size")


def fork(source, out, iteration: int | None = None, *, refit: bool = False,
         **overrides) -> Path:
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
    fitted on the copied MPC episodes, as the loop would have after that iteration's fit.
    ``out/fork.json`` records the source, the iteration, the changes and ``refit``. A fork
    with no changes continues exactly as resuming ``source`` would."""
    import shutil

    from course_lib.models import DynamicsModel

    if not isinstance(refit, bool):
        raise ValueError(f"refit: got {refit!r}, expected True or False")
    src = RunFolder.open(source)
    config = src.config()
    unknown = sorted(set(overrides) - set(config.to_dict()))
    if unknown:
        raise ValueError(f"fork: {unknown} are not RunConfig settings")
    bad = sorted(set(overrides) & set(FORK_FIXED))
    if bad:
        raise ValueError(f"fork: cannot change {bad}: they shape the data the fork copies; "
                         f"changeable are the loop's later rounds, the fits and the planner "
                         f"(and, with refit, the model's shape)")
    shape = sorted(k for k in set(overrides) & set(FORK_REFIT)
                   if overrides[k] != config.to_dict().get(k))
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
        overrides["iterations"] = max(config.iterations, iteration)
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
        for name in (f"fit_{it:03d}.json", f"value_{it:03d}.json"):
            if (src.path / "curves" / name).exists() and not (refit and it == iteration):
                shutil.copy2(src.path / "curves" / name, folder.path / "curves" / name)
    if refit:  # a fresh model of the new shape on the data through ``iteration``
        _Session(folder, new, None)._fit(iteration, fresh=True)
    if new.value_weight > 0 or new.cost_to_go_weight > 0:
        model = DynamicsModel.load(folder.checkpoint_path(iteration), device=new.device)
        features = value_features(new)
        wanted = (new.value_discount, None if features is None else tuple(features))
        if model.value is None or (model.value.discount, model.value.features) != wanted:
            buffer = folder_buffer(folder, model.state_dim, model.action_dim,
                                   capacity=new.buffer_capacity)
            model.value, scores = fit_value(buffer.arrays(), model.state_dim,
                                            new.value_discount,
                                            seed=new.seed * 1000 + iteration,
                                            device=model.device, features=features)
            if scores is not None:
                model.save(folder.checkpoint_path(iteration))
                atomic_write_json(folder.path / "curves" / f"value_{iteration:03d}.json",
                                  scores)
    folder.write_progress(folder.rows())
    atomic_write_json(folder.path / "fork.json",
                      {"source": str(src.path), "iteration": iteration,
                       "changes": {k: v for k, v in new.to_dict().items()
                                   if v != config.to_dict().get(k)},
                       **({"refit": True} if refit else {})})
    os.replace(tmp, out)
    return out


def evaluate(run, episodes: int | None = None, iteration: int | None = None,
             seed: int | None = None, progress: bool = False, log=None) -> dict:
    """Evaluate a run's model (latest checkpoint, or ``iteration``) for new episodes.

    Writes ``evaluation.json`` into the run folder and returns its dict: per-episode J_r,
    J_c and goals, their means and standard deviations.
    """
    folder = RunFolder.open(run)
    config = folder.config()
    found = folder.latest_checkpoint()
    if found is None:
        raise FileNotFoundError(f"{folder.path}: no checkpoint yet (no fit has finished)")
    if iteration is None:
        iteration = found[0]
    if not folder.checkpoint_path(iteration).exists():
        raise ValueError(f"iteration: got {iteration}, but {folder.checkpoint_path(iteration)} "
                         "does not exist")
    episodes = config.eval_episodes if episodes is None else episodes
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes: got {episodes!r}, expected a positive integer")

    import torch

    before = torch.get_num_threads()
    if config.threads is not None:  # as in train: small planning batches, few threads
        torch.set_num_threads(config.threads)
    try:
        return _evaluate(folder, config, iteration, episodes, seed, progress, log)
    finally:
        torch.set_num_threads(before)


def _evaluate(folder, config, iteration, episodes, seed, progress, log) -> dict:
    from course_lib.models import DynamicsModel

    model = DynamicsModel.load(folder.checkpoint_path(iteration), device=config.device)
    env = make_env(config)
    agent = make_agent(config, model, env.action_space, env)
    if shielded(config, "eval"):
        from course_lib.safety import ShieldedAgent

        agent = ShieldedAgent(make_shield(config, env, model), agent)
    base = config.seed + 10_000 if seed is None else seed
    results = []
    for i in range(episodes):
        ep = run_episode(env, agent, seed=episode_seed(base, iteration, "evaluate", i),
                         max_steps=config.max_episode_steps, progress=progress,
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


__all__ = ["RunResult", "episode_seed", "evaluate", "fit_value", "folder_buffer", "make_agent",
           "make_env", "make_model", "make_shield", "shielded", "summarize", "train"]
