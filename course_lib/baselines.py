"""The model-free baseline of thesis 3.5: unconstrained TRPO (sb3-contrib) on the same env.

TRPO sees the plain Gymnasium env (and ignores ``info["cost"]``, as in the thesis), as
``n_envs`` copies stepped together (`course_lib.envs.vector`), and writes the MPC runs'
``progress.csv`` columns, one row per episode, so `course_lib.mpc.plots` draws both on one
figure. A run checkpoints atomically after every rollout and resumes from its folder,
losing only the episodes in flight.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from course_lib.mpc.runfolder import RunFolder, atomic_write_json, read_progress, run_lock
from course_lib.validation import check_positive


@dataclass
class TRPOConfig:
    """TRPO settings: sb3-contrib's defaults, except the rollout size (one Goal episode per
    rollout is too few for a stable step; 4 episodes per update). ``n_steps`` counts the
    steps of all ``n_envs`` copies together. None: for the Goal envs as many copies (up to
    16) as leave each copy two 1000-step episodes of ``total_steps``; else 1."""

    env_id: str = "course_lib/SafeCarGoal1-v0"
    total_steps: int = 1_000_000
    seed: int = 0
    n_steps: int = 4096
    batch_size: int = 128
    learning_rate: float = 1e-3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    target_kl: float = 0.01
    net_arch: tuple[int, ...] = (64, 64)
    device: str = "cpu"
    n_envs: int | None = None

    def validate(self) -> TRPOConfig:
        for name in ("total_steps", "n_steps", "batch_size"):
            check_positive(name, getattr(self, name), integer=True)
        check_positive("learning_rate", self.learning_rate)
        if self.n_envs is not None:
            check_positive("n_envs", self.n_envs, integer=True)
        return self

    @property
    def envs(self) -> int:
        goal = "Goal" in self.env_id
        return self.n_envs or (max(1, min(16, self.total_steps // 2000)) if goal else 1)


def train_trpo(out_dir, config: TRPOConfig | None = None, *, progress: bool = True) -> Path:
    """Train (or resume) TRPO into ``out_dir``; returns the folder."""
    with run_lock(out_dir):
        return _train_trpo(out_dir, config, progress)


def _train_trpo(out_dir, config: TRPOConfig | None, progress: bool) -> Path:
    try:
        from sb3_contrib import TRPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError as err:  # pragma: no cover - the baseline extra is not installed
        raise ImportError("the TRPO baseline needs sb3-contrib: "
                          "pip install -e '.[baseline]'") from err

    out = Path(out_dir)
    ckpt, state_path = out / "checkpoints" / "trpo.zip", out / "checkpoints" / "state.json"
    if (out / "config.json").exists():
        saved = json.loads((out / "config.json").read_text())
        if config is not None and config.total_steps > saved["total_steps"]:
            saved["total_steps"] = config.total_steps  # extend a finished run
        saved["net_arch"] = tuple(saved["net_arch"])
        saved.setdefault("n_envs", 1)  # runs from before the copies
        config = TRPOConfig(**{k: v for k, v in saved.items() if k != "algorithm"})
    config = (config or TRPOConfig()).validate()
    config = replace(config, n_envs=config.envs)  # saved as a number: a resumed run keeps it
    import course_lib  # noqa: F401  (registers the env ids)

    venv = _vec_env(VecEnv, config.env_id, config.envs)
    venv.seed(config.seed)
    rows: list[dict] = []
    start_steps, wall_offset = 0, 0.0
    if ckpt.exists() and state_path.exists():
        state = json.loads(state_path.read_text())
        start_steps, wall_offset = state["env_steps"], state["wall_s"]
        rows = [r for r in read_progress(out) if r["env_steps"] <= start_steps]
        try:
            model = TRPO.load(ckpt, env=venv, device=config.device)
        except Exception as err:  # a damaged zip: refused before the folder changes
            raise ValueError(f"{ckpt}: cannot be loaded as a TRPO checkpoint ({err})") from None
    else:
        model = TRPO("MlpPolicy", venv, n_steps=max(1, config.n_steps // config.envs),
                     batch_size=config.batch_size,
                     learning_rate=config.learning_rate, gamma=config.gamma,
                     gae_lambda=config.gae_lambda, target_kl=config.target_kl, seed=config.seed,
                     policy_kwargs={"net_arch": list(config.net_arch)}, device=config.device,
                     verbose=0)
    out.mkdir(parents=True, exist_ok=True)  # everything is read: now the folder may change
    atomic_write_json(out / "config.json", {"algorithm": "trpo", **asdict(config)})
    remaining = config.total_steps - start_steps
    if remaining <= 0:
        return out

    class Logger(BaseCallback):
        def _on_training_start(self):
            self.t0 = time.perf_counter() - wall_offset
            self.sums = np.zeros((venv.num_envs, 3))  # return, cost, goals of each copy
            self.steps = start_steps
            self.episode = len(rows)

        def _on_step(self) -> bool:
            self.steps += venv.num_envs
            for i, (info, reward, done) in enumerate(zip(
                    self.locals["infos"], self.locals["rewards"], self.locals["dones"],
                    strict=True)):
                self.sums[i] += (float(reward), info["cost"], info["goal_met"])
                if done:
                    self._episode_row(*self.sums[i].tolist())
                    self.sums[i] = 0.0
            return True

        def _episode_row(self, ret: float, cost: float, goals: float) -> None:
            loss = self.model.logger.name_to_value.get("train/value_loss", math.nan)
            rows.append({"iteration": self.model._n_updates, "episode": self.episode,
                         "env_steps": self.steps, "ep_return": ret, "ep_cost": cost,
                         "goals": int(goals), "plan_ms": math.nan,
                         "wall_s": time.perf_counter() - self.t0, "train_loss": float(loss),
                         "val_loss": math.nan, "phase": "train"})
            self.episode += 1
            if progress:
                print(f"TRPO episode {self.episode:4d}  steps {self.steps:8d}  return "
                      f"{ret:7.2f}  cost {cost:6.1f}  goals {int(goals)}", flush=True)

        def _on_rollout_end(self) -> None:
            _checkpoint(model, out, rows, self.steps, time.perf_counter() - self.t0)

    logger = Logger()
    model.learn(total_timesteps=remaining, callback=logger, reset_num_timesteps=False)
    _checkpoint(model, out, rows, logger.steps, time.perf_counter() - logger.t0)
    venv.close()
    return out


def _vec_env(base: type, env_id: str, n: int):
    """``n`` copies of ``env_id`` (`make_vector`) as a stable-baselines3 VecEnv (``base``)."""
    from course_lib.envs.vector import make_vector

    class Copies(base):
        def __init__(self):
            self.venv = make_vector(env_id, n)
            super().__init__(n, self.venv.single_observation_space,
                             self.venv.single_action_space)

        def reset(self):
            obs, _ = self.venv.reset(seed=self._seeds)
            self._reset_seeds()
            return obs

        def step_async(self, actions):
            self.actions = actions

        def step_wait(self):
            obs, reward, term, trunc, infos = self.venv.step(self.actions)
            final = infos.get("final_info", {})
            out = [{"cost": float(d["cost"][i]), "goal_met": bool(d["goal_met"][i])}
                   for i in range(n) for d in [final if term[i] or trunc[i] else infos]]
            for i in np.flatnonzero(term | trunc):
                out[i].update({"terminal_observation": infos["final_obs"][i],
                               "TimeLimit.truncated": bool(trunc[i] and not term[i])})
            return obs, reward.astype(np.float32), term | trunc, out

        def close(self):
            self.venv.close()

        def get_attr(self, name, indices=None):
            return [getattr(self.venv.envs[i], name) for i in self._get_indices(indices)]

        def set_attr(self, name, value, indices=None):
            for i in self._get_indices(indices):
                setattr(self.venv.envs[i], name, value)

        def env_method(self, name, *args, indices=None, **kwargs):
            return [getattr(self.venv.envs[i], name)(*args, **kwargs)
                    for i in self._get_indices(indices)]

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False for _ in self._get_indices(indices)]

    return Copies()


def _checkpoint(model, out: Path, rows: list[dict], env_steps: int, wall_s: float) -> None:
    """Policy first, then progress, then the counters that say both are complete."""
    (out / "checkpoints").mkdir(parents=True, exist_ok=True)
    tmp = out / "checkpoints" / ".trpo.tmp.zip"
    model.save(tmp)
    tmp.replace(out / "checkpoints" / "trpo.zip")
    RunFolder(out).write_progress(rows)
    atomic_write_json(out / "checkpoints" / "state.json",
                      {"env_steps": int(env_steps), "wall_s": float(wall_s)})


def converged_value(run_dir, column: str, last_fraction: float = 0.1) -> float:
    """Mean of ``column`` over the last ``last_fraction`` of a run's episodes: the "value at
    convergence" drawn dashed in the thesis's Fig. 27-28."""
    rows = [r for r in read_progress(run_dir) if r.get("phase", "train") != "random"]
    if not rows:
        raise ValueError(f"run_dir: {run_dir} has no episodes")
    n = max(1, int(len(rows) * last_fraction))
    return float(np.mean([r[column] for r in rows[-n:]]))
