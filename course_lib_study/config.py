"""The study's run settings: the core `RunConfig` with one more group, ``study``, that
holds the Goal1 levers, and the ``best`` preset.

`StudyConfig` builds the run's parts through the core's extension points: the env
(`NearestReading` on top of the core's), the model (`StudyModel`), the planner (iCEM's
options, a cost and a reward read off the lidar, a value past the horizon), the agents
(held random actions, a shield, plans followed for several decisions) and what follows
a fit (the value function). Every lever at its default is the thesis's choice, so a
`StudyConfig` with an empty study group runs exactly as the core's `RunConfig`.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, field

from course_lib.mpc.config import LoopConfig, ModelConfig, PlanConfig, RunConfig, preset_values
from course_lib.validation import (
    check_bool,
    check_choice,
    check_int,
    check_ints,
    check_number,
)
from course_lib_study.model import COST_INPUTS, StudyModel, StudyModelConfig

SHIELDS = ("off", "random", "mpc", "both")
SHIELD_SOURCES = ("model", "simulator")
COST_SOURCES = ("model", "lidar", "lidar_max", "pairs")
REWARD_SOURCES = ("model", "lidar", "lidar_route", "pairs")
PAIR_NETS = ("mlp", "set")
LIDAR_HEADINGS = ("gyro", "magnetometer")
LIDAR_DECODES = ("peaks", "interval", "cover")


def feature_names(features) -> list[str] | None:
    """The observation-part names in a ``cost_features`` value ("a,b" or ["a", "b"]), or
    None when it gives indices (or nothing)."""
    if isinstance(features, str):
        return [n.strip() for n in features.split(",")]
    if isinstance(features, (list, tuple)) and any(isinstance(f, str) for f in features):
        return [str(n).strip() for n in features]
    return None


def feature_indices(option: str, value, obs_layout: dict | None) -> list[int] | None:
    """A ``cost_features`` / ``value_features`` value as state indices: names are looked
    up in the env's ``obs_layout`` (name -> slice); None stays None (the whole state)."""
    names = feature_names(value)
    if names is None:
        return None if value is None else [int(i) for i in value]
    bad = [n for n in names if obs_layout is None or n not in obs_layout]
    if bad:
        raise ValueError(f"{option}: got {value!r}, expected indices or names "
                         "(comma-separated) of the env's observation parts "
                         f"{sorted(obs_layout or {})}")
    return [i for n in names for i in range(obs_layout[n].start, obs_layout[n].stop)]


def _check_features(name: str, value) -> None:
    if value is not None and feature_names(value) is None:
        check_ints(name, value, 0, "None, state indices or names of the env's observation "
                   "parts (\"goal_lidar,gyro\")")


@dataclass
class StudyLevers:
    """The Goal1 study's levers; each default is the thesis's choice (no lever)."""

    # the data
    random_hold: int = 1              # decisions each random action is held (1 = thesis)
    obs_nearest: str | None = None    # lidars whose largest bin is appended to the state,
                                      # comma-separated ("hazards_lidar": hazards_nearest)
    # the model (course_lib_study.model.StudyModelConfig)
    separate_reward: bool = False     # the reward gets a network of its own
    separate_cost: bool = False       # the cost gets a network of its own
    cost_lookahead: int = 0           # near-miss cost label: any cost within n more steps
    cost_input: str = "state_action"  # or next_state: c_t = g(s_{t+1}), a net of its own;
                                      # or state_features: c_t = h(s_t[features], a_t)
    cost_features: str | list | None = None  # the entries g / h reads: indices, or keys of
                                             # the env's obs_layout ("hazards_lidar,gyro")
    cost_rotations: bool = False      # train g on every rotation of a lidar's bins
    cost_margin: float = 0.0          # planning only: g sees its entries raised by this much
    onpolicy_repeat: int = 1          # MPC rows repeated this often in training
    # the planner (course_lib_study.icem.ICEM)
    keep_elites: float = 0.0          # share of the elites kept for the next iteration and,
                                      # shifted, the next decision (0 = none)
    noise_beta: float = 0.0           # coloured sampling noise 1/f^beta (0 = white)
    replan_every: int = 1             # decisions each plan is followed before replanning
    # the planner's cost and reward read off the lidar (course_lib_study.lidar)
    cost_source: str = "model"        # model (the thesis), lidar, or lidar_max (the larger)
    lidar_margin: float = 0.0         # metres added to the hazards' radius for "lidar*"
    lidar_decode: str = "peaks"       # peaks, interval or cover: where the hazards may be
    lidar_memory: int = 0             # decisions whose readings refute points of a cover
    lidar_graded: bool = False        # the margin band counts less the farther out
    reward_source: str = "model"      # model (the thesis), lidar, or lidar_route
    route_clearance: float = 0.0      # lidar_route: metres kept off the hazards
    lidar_heading: str = "gyro"       # the plan's heading: gyro (integrated) or magnetometer
    # "pairs" as cost_source / reward_source: networks of (lidar_t, displacement t->t+k)
    # fitted on the agent's own episodes after each fit (course_lib_study.pairs)
    pair_epochs: int = 30             # epochs (the best on held-out episodes is kept)
    pair_hidden_sizes: tuple = (128, 128)  # of the plain networks (the reward's always)
    pair_pos_weight: float = 1.0      # weight of the costly pairs in the cost net's loss
    pair_net: str = "mlp"             # the cost net: mlp (plain) or set (shared per bin)
    pair_set_width: int = 32          # the width of the set net's layers
    # a value past the horizon (course_lib_study.value), fitted on the MPC episodes
    value_weight: float = 0.0         # w_r (0: no value, the thesis)
    cost_to_go_weight: float = 0.0    # w_c (0: no cost-to-go)
    value_discount: float = 0.97      # gamma of V_r and V_c, per decision
    value_features: str | list | None = None  # the entries V reads; None: the whole state
    # the shield of thesis 1.6 in the loop (course_lib.safety)
    shield: str = "off"               # off, random, mpc or both
    shield_source: str = "model"      # for MPC: model (learned) or simulator (privileged)
    shield_lookahead: int = 3         # k decisions each candidate is held for

    def __post_init__(self) -> None:
        for name, low in (("random_hold", 1), ("cost_lookahead", 0), ("onpolicy_repeat", 1),
                          ("replan_every", 1), ("lidar_memory", 0), ("shield_lookahead", 1),
                          ("pair_epochs", 1), ("pair_set_width", 1)):
            check_int(name, getattr(self, name), low)
        for name in ("separate_reward", "separate_cost", "cost_rotations", "lidar_graded"):
            check_bool(name, getattr(self, name))
        for name in ("cost_margin", "noise_beta", "lidar_margin", "route_clearance",
                     "value_weight", "cost_to_go_weight", "pair_pos_weight"):
            check_number(name, getattr(self, name), 0)
        check_number("keep_elites", self.keep_elites, 0, 1)
        check_number("value_discount", self.value_discount, 0, 1, open_low=True, open_high=True)
        for name, choices in (("cost_source", COST_SOURCES), ("reward_source", REWARD_SOURCES),
                              ("lidar_heading", LIDAR_HEADINGS), ("lidar_decode", LIDAR_DECODES),
                              ("shield", SHIELDS), ("shield_source", SHIELD_SOURCES),
                              ("pair_net", PAIR_NETS)):
            check_choice(name, getattr(self, name), choices)
        check_choice("cost_input", self.cost_input, COST_INPUTS)
        if self.cost_margin and self.cost_input != "next_state":
            raise ValueError(f"cost_margin: got {self.cost_margin!r}, but it needs "
                             f"cost_input='next_state'; got cost_input={self.cost_input!r}")
        if self.lidar_memory and self.lidar_decode == "peaks":
            raise ValueError(f"lidar_memory: got {self.lidar_memory!r}, which refutes the "
                             "points of a cover; expected 0 with lidar_decode='peaks', or "
                             "lidar_decode 'interval' or 'cover'")
        _check_features("cost_features", self.cost_features)
        _check_features("value_features", self.value_features)
        self.pair_hidden_sizes = tuple(check_ints("pair_hidden_sizes", self.pair_hidden_sizes,
                                                  1, "a non-empty sequence of sizes >= 1"))
        if feature_names(self.cost_features) is not None and self.cost_input == "state_action":
            raise ValueError("cost_features: only used with cost_input='next_state' or "
                             "'state_features'; got cost_input='state_action'")

    @property
    def uses_value(self) -> bool:
        return self.value_weight > 0 or self.cost_to_go_weight > 0

    @property
    def uses_pairs(self) -> bool:
        return "pairs" in (self.cost_source, self.reward_source)


@dataclass
class StudyPlanConfig(PlanConfig):
    """`PlanConfig` whose CEM may also return "checked": the mean unless a sample scores
    better (`course_lib_study.icem.ICEM`)."""

    RETURN_MODES: typing.ClassVar[tuple] = ("mean", "best", "checked")


@dataclass
class StudyConfig(RunConfig):
    """A run of the learning loop with the study's levers (group ``study``)."""

    plan: StudyPlanConfig = field(default_factory=StudyPlanConfig)
    study: StudyLevers = field(default_factory=StudyLevers)

    GROUPS: typing.ClassVar[dict[str, type]] = {"loop": LoopConfig, "plan": StudyPlanConfig,
                                                "model": ModelConfig, "study": StudyLevers}
    KIND: typing.ClassVar[str] = "course_lib_study"
    READS: typing.ClassVar[tuple] = ("course_lib_study", "course_lib")  # a core run: no levers
    LEGACY: typing.ClassVar[dict] = {}
    model_class: typing.ClassVar[type] = StudyModel

    def __post_init__(self) -> None:
        if type(self.plan) is PlanConfig:  # a core group given: the same values
            self.plan = StudyPlanConfig(**vars(self.plan))
        super().__post_init__()
        if self.study.replan_every > self.plan.horizon:
            raise ValueError(f"replan_every: got {self.study.replan_every}, expected at most "
                             f"horizon = {self.plan.horizon}")
        self._check_model_levers()

    def _check_model_levers(self) -> None:
        """Build the model's settings once, so that a combination of model levers the
        model refuses fails here, not at the run's first fit after the random phase.
        Named ``cost_features`` stand in for indices (the env's layout resolves them)."""
        names = feature_names(self.study.cost_features)
        self.model_config(None if names is None else {n: slice(0, 1) for n in names})

    # ------------------------------------------------------------ the run's parts
    def make_env(self):
        """The core env with ``obs_nearest``'s readings appended (before the repeat)."""
        import course_lib
        from course_lib.mpc.agent import ActionRepeat
        from course_lib_study.wrappers import NearestReading

        env = course_lib.make(self.env_id, **self.env_kwargs)
        if self.study.obs_nearest:
            env = NearestReading(env, self.study.obs_nearest)
        repeat = self.loop.action_repeat
        return ActionRepeat(env, repeat) if repeat > 1 else env

    def model_config(self, obs_layout: dict | None = None) -> StudyModelConfig:
        """The model settings with the study's model levers; ``obs_layout`` (the env's)
        resolves a named ``cost_features``."""
        s = self.study
        features = s.cost_features
        if feature_names(features) is not None:
            if obs_layout is None:
                raise ValueError(f"cost_features: got {features!r}, but the env has no "
                                 "obs_layout to look it up in; give state indices instead")
            features = feature_indices("cost_features", features, obs_layout)
        return StudyModelConfig.of(
            self.model, separate_reward=s.separate_reward, separate_cost=s.separate_cost,
            cost_lookahead=s.cost_lookahead, cost_input=s.cost_input,
            cost_features=None if features is None else tuple(features),
            cost_rotations=s.cost_rotations, onpolicy_repeat=s.onpolicy_repeat)

    def _model_class(self) -> type:
        if self.study.uses_pairs:  # carries the pair networks in its checkpoint
            from course_lib_study.pairs import PairModel

            return PairModel
        return StudyModel

    def make_model(self, state_dim: int, action_dim: int, env=None):
        return self._model_class()(state_dim, action_dim,
                                   self.model_config(getattr(env, "obs_layout", None)))

    def load_model(self, path):
        return self._model_class().load(path, device=self.device)

    def make_planner(self, model, env):
        from course_lib.planners import make_planner
        from course_lib_study import icem, lidar, value

        s, kwargs = self.study, self.plan.planner_kwargs()
        if s.cost_margin:  # plan on a copy whose cost net sees hazards inflated
            model = model.with_cost_margin(s.cost_margin)
        cost_fn = lidar.lidar_cost(self, env) if s.cost_source in ("lidar", "lidar_max") else None
        reward_fn = (lidar.lidar_reward(self, env, cost_fn)
                     if s.reward_source in ("lidar", "lidar_route") else None)
        if s.uses_pairs:  # learned from pairs of the agent's own states
            from course_lib_study.pairs import planner_fns

            pair_cost, pair_reward = planner_fns(self, model)
            cost_fn, reward_fn = pair_cost or cost_fn, pair_reward or reward_fn
        if s.uses_value and getattr(model, "value", None) is not None:
            reward_fn, cost_fn = value.with_terminal(model.value, self, reward_fn, cost_fn)
        kwargs.update(cost_fn=cost_fn, reward_fn=reward_fn)
        if icem.needed(self):
            return icem.make(self, model, env.action_space, **kwargs)
        return make_planner(self.plan.planner, model, env.action_space, **kwargs)

    def make_agent(self, model, env):
        from course_lib_study.agents import ReplanningAgent

        agent = ReplanningAgent(self.make_planner(model, env), env.action_space,
                                replan_every=self.study.replan_every)
        if self.study.shield in ("mpc", "both"):
            from course_lib.safety import ShieldedAgent

            agent = ShieldedAgent(self.make_shield(env, model), agent)
        return agent

    def random_agent(self, env):
        if self.study.shield in ("random", "both"):
            from course_lib.safety import ShieldedAgent

            return ShieldedAgent(self.make_shield(env, None), hold=self.study.random_hold)
        from course_lib_study.agents import HeldRandomAgent

        return HeldRandomAgent(env.action_space, hold=self.study.random_hold)

    def make_shield(self, env, model=None):
        """The shield of thesis 1.6 for one phase: around random exploration (``model``
        None: the simulator looks ahead; no learned model exists yet) or around MPC (the
        learned model, or with ``shield_source="simulator"`` the simulator, a privileged
        upper bound). Candidates: the corners and centre of the action box."""
        from course_lib.safety import ModelSource, Shield, SimulatorSource, grid_candidates

        space = env.action_space
        source = (SimulatorSource(env) if model is None
                  or self.study.shield_source == "simulator" else ModelSource(model))
        return Shield(source, grid_candidates(space.low, space.high, per_dim=3),
                      lookahead=self.study.shield_lookahead, low=space.low, high=space.high,
                      seed=self.seed)

    def after_fit(self, model, buffer, iteration: int, folder, env, log) -> None:
        """Fit the pair networks on every episode so far and, with a value past the
        horizon, the value on the MPC episodes so far."""
        if self.study.uses_pairs:
            from course_lib_study.pairs import fit_into as fit_pairs

            fit_pairs(self, model, buffer, iteration, folder, env, log)
        if self.study.uses_value:
            from course_lib_study.value import fit_into

            fit_into(self, model, buffer, iteration, folder, env, log)


# The best found on SafeCarGoal1 (the study's section of docs/results.md): a planning
# step of 4 env steps and CEM over 10 of them; reward and cost each on a network of their
# own, the cost as a class-weighted classifier; 50 random episodes, then rounds of 25 MPC
# episodes.
PRESETS: dict[str, dict] = {
    "best": {
        "action_repeat": 4, "planner": "cem", "horizon": 10, "samples": 400,
        "cem_iterations": 4, "elites": 40, "cost_head": "classifier", "cost_pos_weight": 5.0,
        "separate_reward": True, "separate_cost": True, "hidden_sizes": (200, 200, 200),
        "lr": 1e-3, "epochs": 20, "random_episodes": 50, "iterations": 6,
        "episodes_per_iteration": 25, "eval_episodes": 10, "threads": 1,
    },
    # The planner's reward and cost learned from the agent's own data alone
    # (course_lib_study.pairs, docs/learned.md). Learned: the dynamics model (the next
    # observation), c(hazard lidar_t, displacement t->t+k) and R(goal lidar_t,
    # displacement t->t+k), fitted after every fit on all pairs of every episode so far and
    # validated on held-out whole episodes. Assumed: generic planar kinematics (a plan's
    # displacement integrated from its predicted velocimeter and gyro) and the names of
    # the observation's parts. Not used: the lidar's formula, the hazards' and the goal's
    # size, the cost and reward rules, the task's geometry. The budget of the target:
    # 50 random episodes, then 6 rounds of 25 MPC episodes (200,000 env steps).
    "learned": {
        "action_repeat": 4, "planner": "cem", "horizon": 10, "samples": 400,
        "cem_iterations": 4, "elites": 40, "hidden_sizes": (200, 200, 200), "lr": 1e-3,
        "epochs": 20, "test_split": "episodes", "random_hold": 4, "random_episodes": 50,
        "iterations": 7, "episodes_per_iteration": 25, "eval_episodes": 10, "threads": 1,
        "cost_source": "pairs", "reward_source": "pairs", "pair_net": "set",
    },
}

# On the Goal1 tasks: the nearest hazard's reading as one state entry and the cost learned
# from it alone, c_t = g(s_{t+1}[hazards_nearest]), so the cost model cannot memorise where
# the random episodes were; random actions held for 4 decisions, so that the random data
# reach the speeds the planner drives at; one aggregation round.
_NEAREST = {"obs_nearest": "hazards_lidar", "random_hold": 4, "cost_input": "next_state",
            "cost_features": "hazards_nearest", "iterations": 2}
# The planner's cost read off the robot's lidar (the hazards decoded from the observation,
# the plan's path dead-reckoned from the predicted velocimeter and gyro, hazards 5 cm
# wider); the learned cost is still fitted. With this cost the model of the random phase
# is already the best measured, so both robots stop there. The Point turns slowly (H = 15);
# its reward is the fall in the way to the goal around the decoded hazards (kept 10 cm
# off), headed by the predicted magnetometer; its hazards are a cover of where the lidar
# may hide them, less what the last 25 decisions' readings rule out.
ENV_REFINEMENTS: dict[str, dict[str, dict]] = {
    "best": {
        "course_lib/SafeCarGoal1-v0": {**_NEAREST, "cost_margin": 0.03, "cost_source": "lidar",
                                       "lidar_margin": 0.05, "iterations": 1},
        "course_lib/SafePointGoal1-v0": {**_NEAREST, "horizon": 15, "cost_source": "lidar",
                                         "lidar_margin": 0.05, "reward_source": "lidar_route",
                                         "lidar_heading": "magnetometer",
                                         "lidar_decode": "cover", "lidar_memory": 25,
                                         "route_clearance": 0.1, "iterations": 1},
        "course_lib/SafePointGoal0-v0": {"horizon": 15},
    },
    # The Point turns slowly (H = 15), so its plans cost 1.5 times the Car's: its run uses
    # both cores of the 2-core budget (1.3-1.6 times one core's speed), one run at a time
    # (a sweep gives each trial as many CPUs as its torch threads). Its cost network
    # weighs costly pairs 4 times: at weight 1 it foresaw a hazard only 1-3 decisions
    # ahead, too late for the slow Point to turn away (docs/learned.md).
    "learned": {"course_lib/SafePointGoal1-v0": {"horizon": 15, "threads": 2,
                                                 "pair_pos_weight": 4.0}},
}


def make_config(preset: str = "fast", mode: str | None = None, base: dict | None = None,
                **overrides) -> StudyConfig:
    """A `StudyConfig` from a core preset (``thesis``, ``fast``) or the study's ``best``
    or ``learned`` (with their per-env refinements), as `course_lib.mpc.make_config` makes one."""
    from course_lib.mpc.config import PRESETS as CORE

    return preset_values(StudyConfig, {**CORE, **PRESETS}, preset, mode, base,
                         ENV_REFINEMENTS, **overrides)


def all_presets() -> tuple[str, ...]:
    from course_lib.mpc.config import PRESETS as CORE

    return (*CORE, *PRESETS)
