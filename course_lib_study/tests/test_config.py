"""The study's run settings (`StudyConfig`): every committed run folder still loads, a
study config never passes for a core one, the JSON form round-trips, and the ``best``
preset is the one the study's runs were made with."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from course_lib.cli import main as core_main
from course_lib.mpc import RunConfig
from course_lib.mpc.config import PRESETS as CORE_PRESETS
from course_lib.mpc.runfolder import RunFolder
from course_lib_study import ENV_REFINEMENTS, PRESETS, StudyConfig, StudyLevers, make_config

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "docs" / "runs"
CONFIGS = sorted(RUNS.rglob("config.json"))
CAR, POINT = "course_lib/SafeCarGoal1-v0", "course_lib/SafePointGoal1-v0"


def _plain(value):
    """Tuples as lists, as the JSON form holds them."""
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _is_loop_run(path: Path) -> bool:
    """Run folders of the learning loop; the TRPO baseline's hold its own settings."""
    return "algorithm" not in json.loads(path.read_text())


LOOP_CONFIGS = [p for p in CONFIGS if _is_loop_run(p)]


def _has_levers(config: StudyConfig) -> bool:
    return config.study != StudyLevers() or config.plan.return_mode == "checked"


def test_the_committed_runs_are_found():
    assert len(LOOP_CONFIGS) >= 50 and any("study" in p.parts for p in LOOP_CONFIGS)
    baselines = [p for p in CONFIGS if p not in LOOP_CONFIGS]   # not the loop's runs
    assert all(json.loads(p.read_text())["algorithm"] == "trpo" for p in baselines)


@pytest.mark.parametrize("path", LOOP_CONFIGS, ids=lambda p: str(p.relative_to(RUNS).parent))
def test_every_committed_run_loads_with_the_study_config(path):
    data = json.loads(path.read_text())
    config = StudyConfig.from_dict(data)
    # the flat form migrates and the nested one reads back: every setting it holds is the
    # loaded config's
    for name, value in data.items():
        if name == "model_extra":
            for key, extra in value.items():
                assert _plain(getattr(config.model, key)) == extra, (name, key)
        elif name == "kind":  # the nested form names the package whose config it is
            assert value == "course_lib_study", value
        elif name in ("loop", "model", "plan", "study") and isinstance(value, dict):
            for key, setting in value.items():
                assert _plain(getattr(getattr(config, name), key)) == setting, (name, key)
        else:
            assert _plain(config.get(name)) == value, name
    assert StudyConfig.from_dict(json.loads(config.to_json())) == config
    if _has_levers(config):
        # the core refuses a study run in one line that names the study's package
        with pytest.raises(ValueError, match="course_lib_study") as err:
            RunConfig.from_dict(data)
        assert "\n" not in str(err.value)
    else:
        core = RunConfig.from_dict(data)
        for name in core.flat_names():
            assert core.get(name) == config.get(name), name


def test_committed_runs_both_with_and_without_study_levers_exist():
    loaded = [StudyConfig.from_dict(json.loads(p.read_text())) for p in LOOP_CONFIGS]
    with_levers = sum(_has_levers(c) for c in loaded)
    assert 0 < with_levers < len(loaded)


def test_a_study_config_is_refused_by_the_core_in_one_line(tmp_path, capsys):
    config = make_config("best", mode="ci", env_id=CAR)
    data = config.to_dict()
    assert data["kind"] == "course_lib_study"
    with pytest.raises(ValueError) as err:
        RunConfig.from_dict(data)
    message = str(err.value)
    assert "\n" not in message and "course_lib_study" in message
    # even one whose levers are all off: the file says which package made it
    with pytest.raises(ValueError, match="course_lib_study"):
        RunConfig.from_dict(StudyConfig().to_dict())
    # so does a run folder, and the core's command line answers in one line
    folder = RunFolder.create(tmp_path / "run", config)
    with pytest.raises(ValueError, match="course_lib_study"):
        folder.config()
    assert folder.config(StudyConfig) == config
    for args in (["train", "--out", str(folder.path), "--resume"],
                 ["train", "--config", str(folder.path), "--out", str(tmp_path / "again")]):
        assert core_main(args) == 2
        err_text = capsys.readouterr().err.strip()
        assert len(err_text.splitlines()) == 1 and "course_lib_study" in err_text, err_text
        assert "Traceback" not in err_text
    assert not (tmp_path / "again").exists()


@pytest.mark.parametrize("settings", [
    {},
    {"preset": "best", "env_id": CAR},
    {"preset": "best", "env_id": POINT},
    {"preset": "fast", "env_id": "course_lib/PointMass-v0", "planner": "rce",
     "return_mode": "checked", "keep_elites": 0.25, "noise_beta": 2.0, "replan_every": 2,
     "cost_input": "state_features", "cost_features": [3, 1], "value_weight": 0.5,
     "cost_to_go_weight": 2.0, "value_features": "goal_lidar", "shield": "both",
     "shield_source": "simulator", "ensemble_size": 3, "env_kwargs": {"hazard_radius": 0.3},
     "hidden_sizes": (16, 8), "max_episode_steps": 40, "threads": 2},
])
def test_a_study_config_round_trips_through_its_json_form(settings):
    settings = dict(settings)
    preset = settings.pop("preset", None)
    config = (StudyConfig().replace(**settings) if preset is None
              else make_config(preset, mode="interactive", **settings))
    text = config.to_json()
    back = StudyConfig.from_dict(json.loads(text))
    assert back == config and back.to_json() == text
    assert isinstance(back.model.hidden_sizes, tuple)
    for name in config.flat_names():
        assert back.get(name) == config.get(name), name


# The ``best`` preset as the flat config module held it before the study moved into its
# own package: its values, its per-env refinements and the CI caps.
OLD_BEST = {
    "action_repeat": 4, "planner": "cem", "horizon": 10, "samples": 400, "cem_iterations": 4,
    "elites": 40, "cost_head": "classifier", "cost_pos_weight": 5.0, "separate_reward": True,
    "separate_cost": True, "hidden_sizes": (200, 200, 200), "lr": 1e-3, "epochs": 20,
    "random_episodes": 50, "iterations": 6, "episodes_per_iteration": 25,
    "eval_episodes": 10, "threads": 1,
}
OLD_NEAREST = {"obs_nearest": "hazards_lidar", "random_hold": 4, "cost_input": "next_state",
               "cost_features": "hazards_nearest", "iterations": 2}
OLD_REFINEMENTS = {
    CAR: {**OLD_NEAREST, "cost_margin": 0.03, "cost_source": "lidar", "lidar_margin": 0.05,
          "iterations": 1},
    POINT: {**OLD_NEAREST, "horizon": 15, "cost_source": "lidar", "lidar_margin": 0.05,
            "reward_source": "lidar_route", "lidar_heading": "magnetometer",
            "lidar_decode": "cover", "lidar_memory": 25, "route_clearance": 0.1,
            "iterations": 1},
    "course_lib/SafePointGoal0-v0": {"horizon": 15},
}
OLD_CI_CAPS = {"iterations": 2, "random_episodes": 3, "episodes_per_iteration": 1,
               "eval_episodes": 1, "epochs": 3, "max_episode_steps": 60, "samples": 50}


def _old_best(env_id: str, mode: str) -> dict:
    """Every setting the old flat ``make_config("best", mode, env_id=...)`` gave."""
    defaults = StudyConfig()
    values = {name: defaults.get(name) for name in StudyConfig.flat_names()}
    values.update(OLD_BEST)
    values.update(OLD_REFINEMENTS.get(env_id, {}))
    values["env_id"] = env_id
    if mode == "ci":
        for name, cap in OLD_CI_CAPS.items():
            values[name] = cap if values[name] is None else min(values[name], cap)
        values["hidden_sizes"] = (64, 64)
        values["elites"] = min(values["elites"], values["samples"])
        values["progress"] = False
    return values


@pytest.mark.parametrize("mode", ["interactive", "ci"])
@pytest.mark.parametrize("env_id", [CAR, POINT, "course_lib/SafePointGoal0-v0",
                                    "course_lib/PointMass-v0"])
def test_the_best_preset_is_the_old_flat_one_field_by_field(env_id, mode):
    config = make_config("best", mode=mode, env_id=env_id)
    expected = _old_best(env_id, mode)
    assert set(expected) == set(config.flat_names())
    for name, value in expected.items():
        assert config.get(name) == value, (name, config.get(name), value)
    # the preset lives in the study; the core keeps its own two
    assert set(CORE_PRESETS) == {"thesis", "fast"} and set(PRESETS) == {"best", "learned"}
    assert {**PRESETS["best"], **ENV_REFINEMENTS["best"].get(env_id, {})} == {
        **OLD_BEST, **OLD_REFINEMENTS.get(env_id, {})}


@pytest.mark.parametrize("run", ["car_best_lidar_s0", "car_best_lidar_s1", "car_best_lidar_s2",
                                 "point_best_route_s0"])
def test_the_best_preset_rebuilds_the_committed_best_runs(run):
    """The study's committed best runs were made by the old flat preset: the preset of
    today gives every one of their settings again."""
    saved = StudyConfig.from_dict(json.loads((RUNS / "study" / run / "config.json").read_text()))
    again = make_config("best", mode="interactive", env_id=saved.env_id, seed=saved.seed,
                        progress=saved.progress)
    assert again == saved


def test_overrides_win_over_the_preset_and_the_ci_caps():
    config = make_config("best", mode="ci", env_id=CAR, samples=80, horizon=12,
                         lidar_margin=0.1)
    assert (config.plan.samples, config.plan.horizon, config.study.lidar_margin) == (
        80, 12, 0.1)
    with pytest.raises(ValueError, match="preset: got 'better'"):
        make_config("better")


def test_a_study_config_without_levers_runs_exactly_as_the_core(tmp_path):
    """The extension points change nothing by themselves: with every lever off, the
    study's env, model, fit, planner and agents give the core's run to the last bit."""
    import torch

    from course_lib.mpc import make_config as core_config
    from course_lib.mpc import train

    settings = dict(mode="ci", env_id="course_lib/PointMass-v0", planner="cem", verbose=False,
                    threads=1)
    core = train(core_config("fast", **settings), out=tmp_path / "core").rows
    study = train(make_config("fast", **settings), out=tmp_path / "study").rows
    keys = ("phase", "ep_return", "ep_cost", "goals", "train_loss", "val_loss")
    assert [[r[k] for k in keys] for r in study] == [[r[k] for k in keys] for r in core]
    weights = [torch.load(RunFolder(tmp_path / name).checkpoint()[1])["state_dict"]
               for name in ("core", "study")]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
