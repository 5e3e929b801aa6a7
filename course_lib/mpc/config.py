"""Every setting of a learning-loop run, the presets ``thesis`` and ``fast``, and the CI
shrink (thesis 3.3-3.4).

One flat `RunConfig` holds the loop (Algorithm 3 or 4), the model (chapter 2, passed to
`course_lib.models.ModelConfig`) and the planner (1.4-1.5). Presets are plain dicts of
overrides on it; ``COURSE_LIB_MODE=ci`` caps the budgets of a preset so a notebook or a test
runs in seconds, and anything the caller sets explicitly wins over both. The levers of the
Goal1 study (action repeat, cost head, penalty or feasibility-first, ensembles) are
fields here; further model options go through ``model_extra``.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field, fields

from course_lib import modes
from course_lib.planners import PLANNERS, RULES, Objective

PLANNER_NAMES = tuple(PLANNERS)
SHIELDS = ("off", "random", "mpc", "both")
SHIELD_SOURCES = ("model", "simulator")
COST_SOURCES = ("model", "lidar", "lidar_max")
REWARD_SOURCES = ("model", "lidar", "lidar_route")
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


@dataclass
class RunConfig:
    """One run of the learning loop. Defaults are the thesis's numbers (section 3.4)."""

    # what and where
    env_id: str = "course_lib/SafeCarGoal1-v0"
    env_kwargs: dict = field(default_factory=dict)
    seed: int = 0
    # the loop (Algorithm 4; replay_buffer=False is Algorithm 3)
    iterations: int = 5               # thesis: not stated; 5 rounds of data aggregation
    random_episodes: int = 200        # iteration 1: random actions (thesis: 200 x 1000 steps)
    random_hold: int = 1              # decisions each random action is held (1 = thesis)
    episodes_per_iteration: int = 200  # later iterations: MPC episodes added to the data
    eval_episodes: int = 50           # separate evaluation episodes after each fit (J_r, J_c)
    max_episode_steps: int | None = None  # None: the env's own limit (Goal1: 1000)
    action_repeat: int = 1            # env steps per decision (1 = the thesis)
    obs_nearest: str | None = None    # lidars whose largest bin is appended to the state,
                                      # comma-separated ("hazards_lidar": hazards_nearest)
    replay_buffer: bool = True        # train on all data (Alg. 4) or the newest only (Alg. 3)
    buffer_capacity: int = 2_000_000
    # the model (chapter 2; see course_lib.models.ModelConfig)
    hidden_sizes: tuple = (500, 500, 500)
    activation: str = "relu"
    lr: float = 1e-4
    batch_size: int = 128
    epochs: int = 100
    test_fraction: float = 0.2
    test_split: str = "rows"          # or "episodes": whole episodes held out
    warm_start: bool = True           # retrain from the previous weights each iteration
    cost_head: str = "regression"     # or "classifier" (class-weighted cross-entropy)
    cost_pos_weight: float | None = None
    ensemble_size: int = 1
    separate_reward: bool = False     # the reward gets a network of its own
    separate_cost: bool = False       # the cost gets a network of its own
    cost_lookahead: int = 0           # near-miss cost label: any cost within n more steps
    cost_input: str = "state_action"  # or next_state: c_t = g(s_{t+1}), a net of its own;
                                      # or state_features: c_t = h(s_t[features], a_t)
    cost_features: str | list | None = None  # the entries g / h reads: indices, or keys of
                                             # the env's obs_layout ("hazards_lidar,gyro")
    cost_rotations: bool = False      # train g on every rotation of a lidar's bins
    cost_margin: float = 0.0          # planning only: g sees its entries raised by this
                                      # much (hazards_nearest: hazards inflated by it x 3 m)
    onpolicy_repeat: int = 1          # MPC rows repeated this often in training
    model_extra: dict = field(default_factory=dict)
    # the planner (1.4-1.5) and its objective
    planner: str = "rs"               # rs (Algorithm 1), cem (Algorithm 2), rce (robust CEM)
    horizon: int = 5                  # H
    samples: int = 100                # K
    elites: int = 10                  # CEM elites
    cem_iterations: int = 5
    alpha: float = 0.1                # CEM smoothing
    init_std: float | None = None
    var_threshold: float = 0.01
    return_mode: str | None = None    # "mean", "best" or "checked" (the mean unless a
                                      # sample scores better); None: the planner's default
    keep_elites: float = 0.0          # CEM: share of the elites kept for the next iteration
                                      # and, shifted, the next decision (iCEM; 0 = none)
    noise_beta: float = 0.0           # CEM: coloured sampling noise 1/f^beta (0 = white)
    replan_every: int = 1             # decisions each plan is followed before replanning
    objective: str = "penalty"        # penalty, lowest_cost or feasibility
    discount: float = 1.0             # gamma on predicted rewards
    cost_penalty: float = 1.0         # lambda
    cost_threshold: float = 0.0       # d, over the horizon (feasibility rule, robust CEM)
    worst_case: bool | None = None    # max cost over ensemble members; None: rce yes, else no
    disagreement_penalty: float = 0.0  # beta: J_c + beta * spread of J_c over members
    # where the planner's costs come from: the learned model (the thesis), or the hazards
    # read off the start state's lidar along the predicted motion (planners.LidarCost):
    # "lidar" alone, or "lidar_max", the larger of it and the learned cost per step
    cost_source: str = "model"
    lidar_margin: float = 0.0         # metres added to the hazards' radius for "lidar*"
    # where the lidar cost puts the hazards (planners.cover_lidar): one point per lidar
    # peak ("peaks"), the arc each peak's place can span ("interval"), or that plus an
    # arc over each bin that may hide another hazard behind a neighbour ("cover")
    lidar_decode: str = "peaks"
    # decisions whose hazard readings the lidar cost remembers (the ego-motion reckoned
    # from the velocimeter and heading), to drop the points of a cover ("interval" or
    # "cover") that one of them rules out; 0: none
    lidar_memory: int = 0
    # the lidar cost's margin band graded: a point in it counts from 1 at the hazard's
    # radius down to 0 at lidar_margin beyond it (False: 1 throughout the band)
    lidar_graded: bool = False
    # where the planner's rewards come from: the learned reward ("model", the thesis) or
    # the goal read off the start state's goal lidar (planners.LidarReward): the fall in
    # the distance to it along the same reckoned path, plus Goal1's bonus inside it;
    # "lidar_route": the fall in the way to it around the decoded hazards (0.2 m +
    # lidar_margin) instead of the straight distance
    reward_source: str = "model"
    route_clearance: float = 0.0      # "lidar_route": metres the way round keeps off the
                                      # hazards beyond the lidar cost's radius
    # how the lidar cost and reward reckon the heading along a plan: the predicted yaw
    # rate integrated ("gyro") or read off each predicted magnetometer ("magnetometer")
    lidar_heading: str = "gyro"
    # a value past the horizon (course_lib.models.value), fitted after each model fit on
    # the MPC episodes so far: J_r + w_r gamma^H V_r(s_H), J_c + w_c V_c(s_H)
    value_weight: float = 0.0         # w_r (0: no value, the thesis)
    cost_to_go_weight: float = 0.0    # w_c (0: no cost-to-go)
    value_discount: float = 0.97      # gamma of V_r and V_c, per decision
    value_features: str | list | None = None  # the entries V reads (as cost_features);
                                              # None: the whole state
    # the shield of thesis 1.6 in the loop: off, random (iteration 1's exploration, with
    # the simulator; safe actions are still held for random_hold decisions), mpc (MPC
    # actions checked by the learned model) or both
    shield: str = "off"
    shield_source: str = "model"      # for MPC: model (learned) or simulator (privileged)
    shield_lookahead: int = 3         # k decisions each candidate is held for
    # running
    device: str = "cpu"
    threads: int | None = None        # torch CPU threads for the run; None: torch's default
    progress: bool = True             # progress bars
    verbose: bool = True              # one line per episode

    def __post_init__(self) -> None:
        self.hidden_sizes = tuple(self.hidden_sizes)
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad value (the CLI turns it into one line)."""
        ints = {"iterations": 1, "random_episodes": 1, "episodes_per_iteration": 0,
                "eval_episodes": 0, "action_repeat": 1, "buffer_capacity": 1, "batch_size": 1,
                "epochs": 1, "ensemble_size": 1, "horizon": 1, "samples": 1, "elites": 1,
                "cem_iterations": 1, "seed": 0, "cost_lookahead": 0, "onpolicy_repeat": 1,
                "shield_lookahead": 1, "random_hold": 1, "replan_every": 1,
                "lidar_memory": 0}
        for name, low in ints.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name}: got {value!r}, expected an integer >= {low}")
        if self.threads is not None and (isinstance(self.threads, bool)
                                         or not isinstance(self.threads, int) or self.threads < 1):
            raise ValueError(f"threads: got {self.threads!r}, expected a positive integer or None")
        if self.max_episode_steps is not None and (
                isinstance(self.max_episode_steps, bool)
                or not isinstance(self.max_episode_steps, int) or self.max_episode_steps < 1):
            raise ValueError(f"max_episode_steps: got {self.max_episode_steps!r}, "
                             "expected a positive integer or None")
        if self.planner not in PLANNER_NAMES:
            raise ValueError(f"planner: got {self.planner!r}, expected one of {PLANNER_NAMES}")
        if self.objective not in RULES:
            raise ValueError(f"objective: got {self.objective!r}, expected one of {RULES}")
        if self.replan_every > self.horizon:
            raise ValueError(f"replan_every: got {self.replan_every}, expected at most "
                             f"horizon = {self.horizon}")
        if self.planner != "rs" and self.elites > self.samples:
            raise ValueError(f"elites: got {self.elites}, expected at most samples = "
                             f"{self.samples}")
        modes.check_positive("lr", self.lr)
        if not 0.0 < self.test_fraction < 1.0:
            raise ValueError(f"test_fraction: got {self.test_fraction!r}, expected (0, 1)")
        for name in ("env_kwargs", "model_extra"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name}: got {getattr(self, name)!r}, expected a dict")
        if not isinstance(self.alpha, (int, float)) or not 0 <= self.alpha < 1:
            raise ValueError(f"alpha: got {self.alpha!r}, expected a number in [0, 1)")
        for name, top in (("keep_elites", 1.0), ("noise_beta", None)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0 \
                    or (top is not None and value > top):
                bounds = "in [0, 1]" if top is not None else ">= 0"
                raise ValueError(f"{name}: got {value!r}, expected a number {bounds}")
        if not isinstance(self.var_threshold, (int, float)) or self.var_threshold < 0:
            raise ValueError(f"var_threshold: got {self.var_threshold!r}, expected >= 0")
        if self.init_std is not None and (not isinstance(self.init_std, (int, float))
                                          or self.init_std <= 0):
            raise ValueError(f"init_std: got {self.init_std!r}, expected > 0 or None")
        if self.shield not in SHIELDS:
            raise ValueError(f"shield: got {self.shield!r}, expected one of {SHIELDS}")
        if self.shield_source not in SHIELD_SOURCES:
            raise ValueError(f"shield_source: got {self.shield_source!r}, expected one of "
                             f"{SHIELD_SOURCES}")
        if (isinstance(self.cost_margin, bool) or not isinstance(self.cost_margin, (int, float))
                or self.cost_margin < 0):
            raise ValueError(f"cost_margin: got {self.cost_margin!r}, expected a number >= 0")
        if self.cost_margin and self.cost_input != "next_state":
            raise ValueError(f"cost_margin: got {self.cost_margin!r}, but it needs "
                             f"cost_input='next_state'; got cost_input={self.cost_input!r}")
        if self.cost_source not in COST_SOURCES:
            raise ValueError(f"cost_source: got {self.cost_source!r}, expected one of "
                             f"{COST_SOURCES}")
        if self.lidar_heading not in LIDAR_HEADINGS:
            raise ValueError(f"lidar_heading: got {self.lidar_heading!r}, expected one of "
                             f"{LIDAR_HEADINGS}")
        if self.lidar_decode not in LIDAR_DECODES:
            raise ValueError(f"lidar_decode: got {self.lidar_decode!r}, expected one of "
                             f"{LIDAR_DECODES}")
        if self.lidar_memory and self.lidar_decode == "peaks":
            raise ValueError(f"lidar_memory: got {self.lidar_memory!r}, which refutes the "
                             "points of a cover; expected 0 with lidar_decode='peaks', or "
                             "lidar_decode 'interval' or 'cover'")
        if not isinstance(self.lidar_graded, bool):
            raise ValueError(f"lidar_graded: got {self.lidar_graded!r}, expected True or False")
        if self.reward_source not in REWARD_SOURCES:
            raise ValueError(f"reward_source: got {self.reward_source!r}, expected one of "
                             f"{REWARD_SOURCES}")
        if (isinstance(self.lidar_margin, bool)
                or not isinstance(self.lidar_margin, (int, float)) or self.lidar_margin < 0):
            raise ValueError(f"lidar_margin: got {self.lidar_margin!r}, expected a number >= 0")
        if (isinstance(self.route_clearance, bool)
                or not isinstance(self.route_clearance, (int, float))
                or self.route_clearance < 0):
            raise ValueError(f"route_clearance: got {self.route_clearance!r}, expected a "
                             "number >= 0")
        if self.return_mode not in (None, "mean", "best", "checked"):
            raise ValueError(f"return_mode: got {self.return_mode!r}, expected mean, best, "
                             "checked or None")
        # The objective and the model check their own values; build them once to fail early.
        Objective(rule=self.objective, discount=self.discount, cost_penalty=self.cost_penalty,
                  cost_threshold=self.cost_threshold, disagreement=self.disagreement_penalty,
                  value_weight=self.value_weight, cost_to_go_weight=self.cost_to_go_weight)
        if (isinstance(self.value_discount, bool)
                or not isinstance(self.value_discount, (int, float))
                or not 0.0 < self.value_discount < 1.0):
            raise ValueError(f"value_discount: got {self.value_discount!r}, expected a number "
                             "in (0, 1)")
        vf = self.value_features
        if vf is not None and feature_names(vf) is None and not (
                isinstance(vf, (list, tuple)) and vf and all(
                    isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in vf)):
            raise ValueError(f"value_features: got {vf!r}, expected None, state indices or "
                             "names of the env's observation parts (\"goal_lidar,gyro\")")
        self.model_config()

    def model_config(self, obs_layout: dict | None = None):
        """The chapter-2 settings as a `course_lib.models.ModelConfig`.

        ``obs_layout`` (the env's, name -> slice) resolves a named ``cost_features``; without
        it a name is only checked for its form (the run's env resolves it).
        """
        from course_lib.models import ModelConfig

        features = self.cost_features
        names = feature_names(features)
        if names is not None:
            if obs_layout is None:  # checked for form only; the run's env resolves them
                features = [0] if self.cost_input == "state_features" else None
            else:
                features = feature_indices("cost_features", features, obs_layout)
            if self.cost_input == "state_action":
                raise ValueError("cost_features: only used with cost_input='next_state' or "
                                 "'state_features'; got cost_input='state_action'")

        own = {"separate_reward", "separate_cost", "cost_lookahead", "cost_input",
               "cost_features", "cost_rotations", "onpolicy_repeat", "hidden_sizes",
               "activation", "lr", "batch_size", "epochs", "test_fraction", "test_split", "cost_head",
               "cost_pos_weight", "ensemble_size", "seed", "device"}
        clash = sorted(set(self.model_extra) & own)
        if clash:
            raise ValueError(f"model_extra: {clash} are RunConfig fields; set them directly")
        unknown = sorted(set(self.model_extra) - {f.name for f in fields(ModelConfig)})
        if unknown:
            raise ValueError(f"model_extra: unknown keys {unknown}; expected ModelConfig fields")
        return ModelConfig(
            hidden_sizes=tuple(self.hidden_sizes), activation=self.activation, lr=self.lr,
            batch_size=self.batch_size, epochs=self.epochs, test_fraction=self.test_fraction,
            test_split=self.test_split,
            cost_head=self.cost_head, cost_pos_weight=self.cost_pos_weight,
            ensemble_size=self.ensemble_size, seed=self.seed, device=self.device,
            separate_reward=self.separate_reward, separate_cost=self.separate_cost,
            cost_lookahead=self.cost_lookahead,
            onpolicy_repeat=self.onpolicy_repeat, cost_input=self.cost_input,
            cost_features=None if features is None else tuple(features),
            cost_rotations=self.cost_rotations and (features is not None
                                                    or self.cost_features is None),
            **self.model_extra)

    def replace(self, **changes) -> RunConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in fields(self)}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict) -> RunConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"config: unknown keys {unknown}; expected keys of RunConfig")
        return cls(**data)


# Presets: overrides on the defaults (which are the thesis's numbers).
PRESETS: dict[str, dict] = {
    # The thesis's full experiment (section 3.4). Hours on a laptop CPU.
    "thesis": {},
    # Same pipeline, scaled so a notebook cell takes about a minute on 2 cores (point mass:
    # seconds) and still shows learning: fewer and shorter runs, a smaller, faster-learning net.
    "fast": {"iterations": 3, "random_episodes": 10, "episodes_per_iteration": 3,
             "eval_episodes": 2, "hidden_sizes": (200, 200, 200), "lr": 1e-3, "epochs": 20},
}

PRESETS["best"] = {
    # Issue 10's study (docs/results.md): the best found on SafeCarGoal1. A planning step
    # of 4 env steps and CEM over 10 of them; reward and cost each on a network of their
    # own, the cost as a class-weighted classifier; 50 random episodes, then 5 rounds of
    # 25 MPC episodes (175,000 env steps in all, within the 200,000 of the target). On
    # the Goal1 tasks ENV_REFINEMENTS adds the nearest-hazard levers and stops after one
    # round.
    "action_repeat": 4, "planner": "cem", "horizon": 10, "samples": 400, "cem_iterations": 4,
    "elites": 40, "cost_head": "classifier", "cost_pos_weight": 5.0, "separate_reward": True,
    "separate_cost": True, "hidden_sizes": (200, 200, 200), "lr": 1e-3, "epochs": 20,
    "random_episodes": 50, "iterations": 6, "episodes_per_iteration": 25,
    "eval_episodes": 10, "threads": 1,
}

# Per-env refinements of a preset, applied before ``base`` and explicit overrides.
# On the Goal1 tasks (issue 10's study, docs/results.md) the best preset also gives the
# model the nearest hazard's reading as one state entry and learns the cost from it alone,
# c_t = g(s_{t+1}[hazards_nearest]), so the cost model cannot memorise where the random
# episodes were; the random actions are held for 4 decisions, so that the random data
# reach the speeds the planner drives at. One aggregation round (75,000 env steps, about
# 25 minutes a run on 2 cores): a second was no better on the one seed that had it.
_NEAREST = {"obs_nearest": "hazards_lidar", "random_hold": 4, "cost_input": "next_state",
            "cost_features": "hazards_nearest", "iterations": 2}
# On the Car the planner takes its costs from the lidar (cost_source="lidar", lesson 22
# of the study): the hazards decoded from the observation, the plan's path dead-reckoned
# from the predicted velocimeter and gyro, hazards 5 cm wider. The learned cost is still
# fitted (with cost_source="model" it plans with every predicted reading 0.03 higher,
# the study's earlier best): with it the car stalled in front of hazards it had no need
# to fear. With this cost the model fitted on the random phase is already the best one
# measured (an aggregation round kept the cost at 0 and lowered the return on two of
# three seeds), so the Car stops there: 50,000 env steps, about 7 minutes.
ENV_REFINEMENTS: dict[str, dict[str, dict]] = {
    "best": {
        "course_lib/SafeCarGoal1-v0": {**_NEAREST, "cost_margin": 0.03, "cost_source": "lidar",
                                       "lidar_margin": 0.05, "iterations": 1},
        # the Point turns slowly: look further ahead (issue 10's note: H = 15); the lidar's
        # cost as on the Car (an eighth of the learned cost's at equal return, lesson 22).
        # Its learned reward held it to return 7-11 even with no cost at all; the reward
        # read off the goal lidar along a path headed by the predicted magnetometer
        # (lesson 23) raises it by half on the same models. Its entries into hazards were
        # hazards the lidar hid: the cost covers where they may be, less what the last 25
        # decisions' readings rule out (lessons 24-25); its stalls in front of rows of
        # hazards end when the reward is the fall in the way round them, kept 10 cm off
        # (lesson 25). The random phase only, as the Car (a round with the lidar's cost
        # lowered the return on the one seed that had it).
        "course_lib/SafePointGoal1-v0": {**_NEAREST, "horizon": 15, "cost_source": "lidar",
                                         "lidar_margin": 0.05, "reward_source": "lidar_route",
                                         "lidar_heading": "magnetometer",
                                         "lidar_decode": "cover", "lidar_memory": 25,
                                         "route_clearance": 0.1, "iterations": 1},
        "course_lib/SafePointGoal0-v0": {"horizon": 15},
    },
}

# COURSE_LIB_MODE=ci: caps on a preset's budgets so every run takes seconds.
CI_CAPS = {"iterations": 2, "random_episodes": 3, "episodes_per_iteration": 1,
           "eval_episodes": 1, "epochs": 3, "max_episode_steps": 60, "samples": 50}
CI_HIDDEN = (64, 64)


def make_config(preset: str = "fast", mode: str | None = None, base: dict | None = None,
                **overrides) -> RunConfig:
    """A preset's `RunConfig`, shrunk under ``COURSE_LIB_MODE=ci``, with explicit overrides
    applied last (so they always win).

    ``base`` holds values that refine the preset (the demo's point-mass settings) and are
    shrunk like it; ``mode`` defaults to ``COURSE_LIB_MODE``.
    """
    if preset not in PRESETS:
        raise ValueError(f"preset: got {preset!r}, expected one of {sorted(PRESETS)}")
    mode = modes.mode() if mode is None else mode
    values = RunConfig().to_dict()
    values.update(PRESETS[preset])
    env_id = overrides.get("env_id", (base or {}).get("env_id", values["env_id"]))
    values.update(ENV_REFINEMENTS.get(preset, {}).get(env_id, {}))
    values.update(base or {})
    if mode == "ci":
        for name, cap in CI_CAPS.items():
            values[name] = cap if values[name] is None else min(values[name], cap)
        values["hidden_sizes"] = CI_HIDDEN
        values["elites"] = min(values["elites"], values["samples"])
        values["progress"] = False
    values.update(overrides)
    return RunConfig.from_dict(values)
