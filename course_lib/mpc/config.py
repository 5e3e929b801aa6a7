"""Every setting of a learning-loop run and the presets ``thesis`` and ``fast`` (3.3-3.4).

A `RunConfig` holds three groups, ``loop`` (Algorithm 3 or 4), ``model`` (chapter 2: the
`ModelConfig` itself) and ``plan`` (1.4-1.5: the planner and its objective), whose
setting names are unique, so ``config.replace(horizon=8)`` and ``--horizon 8`` name one
flat (docs/design.md, "Presets and modes"). Presets are dicts of overrides on the thesis's
defaults; ``COURSE_LIB_MODE=ci`` caps their budgets; explicit values win over both. The
loop builds a run's parts only through a config's methods (`make_env`, `make_model`,
`make_planner`, `make_agent`, `random_agent`, `after_fit`): a package beside the core
extends the loop by subclassing `RunConfig` with a group of its own.
"""

from __future__ import annotations

import dataclasses
import json
import typing
from dataclasses import dataclass, field, fields

from course_lib import modes
from course_lib.models import DynamicsModel, ModelConfig
from course_lib.planners import PLANNERS, RULES, Objective
from course_lib.validation import check_bool, check_choice, check_int, check_number, check_optional


@dataclass
class LoopConfig:
    """The learning loop (Algorithm 4; ``replay_buffer=False`` is Algorithm 3)."""

    iterations: int = 5               # rounds of data aggregation (the thesis does not say)
    random_episodes: int = 200        # iteration 1: random actions (thesis: 200 x 1000 steps)
    episodes_per_iteration: int = 200  # later iterations: MPC episodes added to the data
    eval_episodes: int = 50           # separate evaluation episodes after each fit (J_r, J_c)
    max_episode_steps: int | None = None  # None: the env's own limit (Goal1: 1000)
    action_repeat: int = 1            # env steps per decision (1 = the thesis)
    replay_buffer: bool = True        # train on all data (Alg. 4) or the newest only (Alg. 3)
    buffer_capacity: int = 2_000_000
    warm_start: bool = True           # retrain from the previous weights each iteration

    def __post_init__(self) -> None:
        for name, low in (("iterations", 1), ("random_episodes", 1), ("action_repeat", 1),
                          ("episodes_per_iteration", 0), ("eval_episodes", 0),
                          ("buffer_capacity", 1)):
            check_int(name, getattr(self, name), low)
        check_optional(check_int, "max_episode_steps", self.max_episode_steps, 1)
        check_bool("replay_buffer", self.replay_buffer)
        check_bool("warm_start", self.warm_start)


@dataclass
class PlanConfig:
    """The planner (1.4-1.5) and the objective it ranks plans by (1.3.1)."""

    planner: str = "rs"               # rs (Algorithm 1), cem (Algorithm 2), rce (robust CEM)
    horizon: int = 5                  # H
    samples: int = 100                # K
    elites: int = 10                  # CEM elites
    cem_iterations: int = 5
    alpha: float = 0.1                # CEM smoothing
    init_std: float | None = None     # CEM's first sigma (None: a quarter of the range)
    var_threshold: float = 0.01
    return_mode: str | None = None    # CEM: "mean" or "best"; None: the planner's default
    objective: str = "penalty"        # penalty, lowest_cost or feasibility
    discount: float = 1.0             # gamma on predicted rewards
    cost_penalty: float = 1.0         # lambda
    cost_threshold: float = 0.0       # d, over the horizon (feasibility rule, robust CEM)
    worst_case: bool | None = None    # max cost over ensemble members; None: rce yes, else no
    disagreement_penalty: float = 0.0  # beta: J_c + beta * spread of J_c over members

    RETURN_MODES: typing.ClassVar[tuple] = ("mean", "best")

    def __post_init__(self) -> None:
        check_choice("planner", self.planner, PLANNERS)
        for name in ("horizon", "samples", "elites", "cem_iterations"):
            check_int(name, getattr(self, name), 1)
        check_number("alpha", self.alpha, 0, 1, open_high=True)
        check_optional(check_number, "init_std", self.init_std, 0, open_low=True)
        check_number("var_threshold", self.var_threshold, 0)
        check_optional(check_choice, "return_mode", self.return_mode, self.RETURN_MODES)
        check_optional(check_bool, "worst_case", self.worst_case)
        check_choice("objective", self.objective, RULES)
        check_number("disagreement_penalty", self.disagreement_penalty, 0)
        if self.planner != "rs" and self.elites > self.samples:
            raise ValueError(f"elites: got {self.elites}, expected at most samples = "
                             f"{self.samples}")
        self.make_objective()  # checks the objective's own values

    def make_objective(self) -> Objective:
        return Objective(rule=self.objective, discount=self.discount,
                         cost_penalty=self.cost_penalty, cost_threshold=self.cost_threshold,
                         worst_case=bool(self.worst_case) and self.planner != "rce",
                         disagreement=self.disagreement_penalty)

    def planner_kwargs(self) -> dict:
        """The keyword arguments of `make_planner` for this planner."""
        kwargs = {"horizon": self.horizon, "n_samples": self.samples,
                  "objective": self.make_objective()}
        if self.planner == "rce":
            kwargs.update(cost_threshold=self.cost_threshold,
                          worst_case=True if self.worst_case is None else self.worst_case)
        if self.planner in ("cem", "rce"):
            kwargs.update(n_elites=self.elites, n_iterations=self.cem_iterations,
                          alpha=self.alpha, init_std=self.init_std,
                          var_threshold=self.var_threshold)
            if self.return_mode is not None:
                kwargs["return_mode"] = self.return_mode
        return kwargs


# The model group is `ModelConfig` less what the run sets for it (its seed and device).
RUN_SET = ("seed", "device")


@dataclass
class RunConfig:
    """One run of the learning loop. Defaults are the thesis's numbers (section 3.4)."""

    env_id: str = "course_lib/SafeCarGoal1-v0"
    env_kwargs: dict = field(default_factory=dict)
    seed: int = 0
    loop: LoopConfig = field(default_factory=LoopConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)
    device: str = "cpu"
    threads: int | None = None        # torch CPU threads for the run; None: torch's default
    progress: bool = True             # progress bars
    verbose: bool = True              # one line per episode

    GROUPS: typing.ClassVar[dict[str, type]] = {"loop": LoopConfig, "plan": PlanConfig,
                                                "model": ModelConfig}
    KIND: typing.ClassVar[str] = "course_lib"   # which package's config a file holds
    READS: typing.ClassVar[tuple] = ("course_lib",)  # the kinds `from_dict` takes

    def __post_init__(self) -> None:
        for name, kind in self.GROUPS.items():
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name}: got {type(getattr(self, name)).__name__}, "
                                 f"expected a {kind.__name__}")
        for name, kind in (("env_id", str), ("env_kwargs", dict)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name}: got {getattr(self, name)!r}, expected a {kind.__name__}")
        check_int("seed", self.seed, 0)
        check_optional(check_int, "threads", self.threads, 1)
        check_bool("progress", self.progress)
        check_bool("verbose", self.verbose)
        self.model = self.model.replace(seed=self.seed, device=self.device)

    # ------------------------------------------------------------ names and files
    @classmethod
    def flat_names(cls) -> dict[str, str | None]:
        """Every setting's name -> its group (None: a top-level field)."""
        names: dict[str, str | None] = {f.name: None for f in fields(cls)
                                        if f.name not in cls.GROUPS}
        for group, kind in cls.GROUPS.items():
            for f in fields(kind):
                if f.name not in RUN_SET or kind is not ModelConfig:
                    names.setdefault(f.name, group)
        return names

    def get(self, name: str):
        """A setting by its flat name (``config.get("horizon")``)."""
        group = self.flat_names()[name]
        return getattr(self if group is None else getattr(self, group), name)

    def replace(self, **changes) -> RunConfig:
        """A copy with settings changed, by flat name or by group (``plan={"horizon": 8}``
        or a whole `PlanConfig`); every value is checked again."""
        names = self.flat_names()
        top, grouped = {}, {g: {} for g in self.GROUPS}
        for name, value in changes.items():
            if name in self.GROUPS:
                if isinstance(value, dict):
                    grouped[name].update(value)
                else:
                    top[name] = value
            elif name not in names:
                raise ValueError(f"{name}: not a setting of {type(self).__name__}; expected "
                                 f"one of {sorted(names)}")
            elif names[name] is None:
                top[name] = value
            else:
                grouped[names[name]][name] = value
        for group, values in grouped.items():
            if values:
                base = top.get(group, getattr(self, group))
                top[group] = _replace_group(group, base, values)
        return dataclasses.replace(self, **top)

    def to_dict(self) -> dict:
        out = {"kind": self.KIND}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in self.GROUPS:
                value = {k: v for k, v in _plain(dataclasses.asdict(value)).items()
                         if not (f.name == "model" and k in RUN_SET)}
            out[f.name] = _plain(value)
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict) -> RunConfig:
        """A config from its `to_dict` form, or from the flat form of older run folders
        (every setting at the top, the model's extra options under ``model_extra``)."""
        if not isinstance(data, dict):
            raise ValueError(f"config: got {type(data).__name__}, expected a JSON object")
        data = dict(data)
        kind = data.pop("kind", None)
        if kind is not None and kind not in cls.READS:
            raise ValueError(f"config: made by {kind!r}, not {cls.KIND!r}; run it with "
                             f"python -m {kind} (its own config class)")
        flat = migrate_flat(data, cls.LEGACY, tuple(cls.GROUPS))
        unknown = sorted(set(flat) - set(cls.flat_names()) - set(cls.GROUPS))
        if unknown:
            raise ValueError(f"config: unknown keys {unknown}; expected settings of "
                             f"{cls.__name__}")
        return cls().replace(**flat)

    # Settings of the flat form that no longer exist: name -> (owner, the value of "off")
    LEGACY: typing.ClassVar[dict] = {}

    # ------------------------------------------------------------ the run's parts
    def make_env(self):
        """The CMDP env of a run, in `ActionRepeat` when ``action_repeat > 1``."""
        import course_lib
        from course_lib.mpc.agent import ActionRepeat

        env = course_lib.make(self.env_id, **self.env_kwargs)
        repeat = self.loop.action_repeat
        return ActionRepeat(env, repeat) if repeat > 1 else env

    model_class: typing.ClassVar[type] = DynamicsModel  # what the run fits and loads

    def make_model(self, state_dim: int, action_dim: int, env=None):
        """A fresh model with the run's chapter-2 settings."""
        return self.model_class(state_dim, action_dim, self.model)

    def load_model(self, path):  # a checkpoint of this run's model class
        return self.model_class.load(path, device=self.device)

    def make_planner(self, model, env):
        """The run's planner over ``model`` for ``env``'s action space."""
        from course_lib.planners import make_planner

        return make_planner(self.plan.planner, model, env.action_space,
                            **self.plan.planner_kwargs())

    def make_agent(self, model, env):
        """The MPC agent of a run (receding horizon over `make_planner`)."""
        from course_lib.mpc.agent import MPCAgent

        return MPCAgent(self.make_planner(model, env), env.action_space)

    def random_agent(self, env):
        """The agent of iteration 1's random phase."""
        from course_lib.mpc.agent import RandomAgent

        return RandomAgent(env.action_space)

    def after_fit(self, model, buffer, iteration: int, folder, env, log) -> None:
        """Called after each fit, before its checkpoint is saved (a no-op here)."""


def _replace_group(name: str, base, values: dict):
    hints = typing.get_type_hints(type(base))
    allowed = {f.name for f in fields(base)} - (set(RUN_SET) if name == "model" else set())
    unknown = sorted(set(values) - allowed)
    if unknown:
        raise ValueError(f"{name}: unknown settings {unknown}; expected some of "
                         f"{sorted(allowed)}")
    values = {k: tuple(v) if "tuple" in str(hints[k]) and isinstance(v, list) else v
              for k, v in values.items()}
    return dataclasses.replace(base, **values)


def _plain(value):
    """Tuples as lists, recursively (the JSON form)."""
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def migrate_flat(data: dict, legacy: dict, groups: tuple) -> dict:
    """Flat settings of any form: groups given as dicts are opened up, ``model_extra``
    joins the model's settings, and `legacy` settings at their "off" value are dropped."""
    flat = {}
    for name, value in data.items():
        if name == "model_extra":
            if not isinstance(value, dict):
                raise ValueError(f"model_extra: got {value!r}, expected a dict")
            flat.setdefault("model", {}).update(value)
        elif name in groups and isinstance(value, dict):
            flat.setdefault(name, {}).update(value)
        elif name in legacy:
            owner, off = legacy[name]
            if value != off:
                raise ValueError(f"{name}: got {value!r}, a setting of {owner}; run this "
                                 f"config with python -m {owner}")
        else:
            flat[name] = value
    return flat


# The Goal1 study's settings in the flat form, at their "off" values: a run folder of the
# core that holds them loads, and any other value names the package that reads it.
_STUDY_OFF = dict(
    random_hold=1, obs_nearest=None, separate_reward=False, separate_cost=False,
    cost_lookahead=0, cost_input="state_action", cost_features=None, cost_rotations=False,
    cost_margin=0.0, onpolicy_repeat=1, keep_elites=0.0, noise_beta=0.0, replan_every=1,
    cost_source="model", lidar_margin=0.0, lidar_decode="peaks", lidar_memory=0,
    lidar_graded=False, reward_source="model", route_clearance=0.0, lidar_heading="gyro",
    value_weight=0.0, cost_to_go_weight=0.0, value_discount=0.97, value_features=None,
    shield="off", shield_source="model", shield_lookahead=3)
RunConfig.LEGACY = {name: ("course_lib_study", off) for name, off in _STUDY_OFF.items()}

# Presets: flat overrides on the defaults (which are the thesis's numbers).
PRESETS: dict[str, dict] = {
    # The thesis's full experiment (section 3.4). Hours on a laptop CPU.
    "thesis": {},
    # Same pipeline, scaled so a notebook cell takes about a minute on 2 cores (point mass:
    # seconds) and still shows learning: fewer and shorter runs, a smaller, faster-learning net.
    "fast": {"iterations": 3, "random_episodes": 10, "episodes_per_iteration": 3,
             "eval_episodes": 2, "hidden_sizes": (200, 200, 200), "lr": 1e-3, "epochs": 20},
}

# COURSE_LIB_MODE=ci: caps on a preset's budgets so every run takes seconds.
CI_CAPS = {"iterations": 2, "random_episodes": 3, "episodes_per_iteration": 1,
           "eval_episodes": 1, "epochs": 3, "max_episode_steps": 60, "samples": 50}
CI_HIDDEN = (64, 64)


def preset_values(config_class, presets: dict, preset: str, mode: str | None = None,
                  base: dict | None = None, refinements: dict | None = None,
                  **overrides) -> RunConfig:
    """A preset's config of ``config_class``: the preset's values, its per-env
    ``refinements`` (``{preset: {env_id: values}}``), ``base`` (refinements of the
    caller's, shrunk like the preset), the CI caps under ``mode="ci"``, then
    ``overrides`` (which always win). ``mode`` defaults to ``COURSE_LIB_MODE``."""
    check_choice("preset", preset, sorted(presets))
    mode = modes.mode() if mode is None else mode
    config = config_class()
    values = dict(presets[preset])
    env_id = overrides.get("env_id", (base or {}).get("env_id", config.env_id))
    values.update((refinements or {}).get(preset, {}).get(env_id, {}))
    values.update(base or {})
    config = config.replace(**values)
    if mode == "ci":
        capped = {}
        for name, cap in CI_CAPS.items():
            value = config.get(name)
            capped[name] = cap if value is None else min(value, cap)
        capped["elites"] = min(config.plan.elites, capped["samples"])
        config = config.replace(**capped, hidden_sizes=CI_HIDDEN, progress=False)
    return config.replace(**overrides)


def make_config(preset: str = "fast", mode: str | None = None, base: dict | None = None,
                **overrides) -> RunConfig:
    """A core preset's `RunConfig` (``thesis`` or ``fast``), shrunk under
    ``COURSE_LIB_MODE=ci``, with explicit overrides applied last (so they always win).

    ``base`` holds values that refine the preset (the demo's point-mass settings) and are
    shrunk like it.
    """
    return preset_values(RunConfig, PRESETS, preset, mode, base, **overrides)
