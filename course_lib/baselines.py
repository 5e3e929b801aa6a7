"""The model-free baseline of thesis 3.5: unconstrained TRPO (sb3-contrib) on the same env.

TRPO sees the plain Gymnasium env (and ignores ``info["cost"]``, as in the thesis) and
writes the MPC runs' ``progress.csv`` columns, one row per episode, so `course_lib.mpc.plots`
draws both on one figure. A run checkpoints atomically after every rollout and resumes from
its folder, losing only the episode in flight.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium
import numpy as np

from course_lib.mpc.runfolder import RunFolder, atomic_write_json, read_progress, run_lock
from course_lib.validation import check_positive


@dataclass
class TRPOConfig:
    """TRPO settings: sb3-contrib's defaults, except the rollout size (one Goal episode per
    rollout is too few for a stable step; 4 episodes per update)."""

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

    def validate(self) -> TRPOConfig:
        for name in ("total_steps", "n_steps", "batch_size"):
            check_positive(name, getattr(self, name), integer=True)
        check_positive("learning_rate", self.learning_rate)
        return self


def train_trpo(out_dir, config: TRPOConfig | None = None, *, progress: bool = True) -> Path:
    """Train (or resume) TRPO into ``out_dir``; returns the folder."""
    with run_lock(out_dir):
        return _train_trpo(out_dir, config, progress)


def _train_trpo(out_dir, config: TRPOConfig | None, progress: bool) -> Path:
    try:
        from sb3_contrib import TRPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import DummyVecEnv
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
        config = TRPOConfig(**{k: v for k, v in saved.items() if k != "algorithm"})
    config = (config or TRPOConfig()).validate()
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "config.json", {"algorithm": "trpo", **asdict(config)})
    import course_lib  # noqa: F401  (registers the env ids)

    venv = DummyVecEnv([lambda: gymnasium.make(config.env_id)])
    venv.seed(config.seed)
    rows: list[dict] = []
    start_steps, wall_offset = 0, 0.0
    if ckpt.exists() and state_path.exists():
        state = json.loads(state_path.read_text())
        start_steps, wall_offset = state["env_steps"], state["wall_s"]
        rows = [r for r in read_progress(out) if r["env_steps"] <= start_steps]
        model = TRPO.load(ckpt, env=venv, device=config.device)
    else:
        model = TRPO("MlpPolicy", venv, n_steps=config.n_steps, batch_size=config.batch_size,
                     learning_rate=config.learning_rate, gamma=config.gamma,
                     gae_lambda=config.gae_lambda, target_kl=config.target_kl, seed=config.seed,
                     policy_kwargs={"net_arch": list(config.net_arch)}, device=config.device,
                     verbose=0)
    remaining = config.total_steps - start_steps
    if remaining <= 0:
        return out

    class Logger(BaseCallback):
        def _on_training_start(self):
            self.t0 = time.perf_counter() - wall_offset
            self.ret = self.cost = self.goals = 0.0
            self.steps = start_steps
            self.episode = len(rows)

        def _on_step(self) -> bool:
            info = self.locals["infos"][0]
            self.steps += 1
            self.ret += float(self.locals["rewards"][0])
            self.cost += float(info.get("cost", 0.0))
            self.goals += float(bool(info.get("goal_met", False)))
            if self.locals["dones"][0]:
                loss = self.model.logger.name_to_value.get("train/value_loss", math.nan)
                rows.append({"iteration": self.model._n_updates, "episode": self.episode,
                             "env_steps": self.steps, "ep_return": self.ret, "ep_cost": self.cost,
                             "goals": int(self.goals), "plan_ms": math.nan,
                             "wall_s": time.perf_counter() - self.t0, "train_loss": float(loss),
                             "val_loss": math.nan, "phase": "train"})
                self.episode += 1
                if progress:
                    print(f"TRPO episode {self.episode:4d}  steps {self.steps:8d}  return "
                          f"{self.ret:7.2f}  cost {self.cost:6.1f}  goals {int(self.goals)}",
                          flush=True)
                self.ret = self.cost = self.goals = 0.0
            return True

        def _on_rollout_end(self) -> None:
            _checkpoint(model, out, rows, self.steps, time.perf_counter() - self.t0)

    logger = Logger()
    model.learn(total_timesteps=remaining, callback=logger, reset_num_timesteps=False)
    _checkpoint(model, out, rows, logger.steps, time.perf_counter() - logger.t0)
    venv.close()
    return out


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
