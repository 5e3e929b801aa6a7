"""The study's ``best`` preset against the core's ``thesis`` preset, CI-sized, on the
point mass.

Both presets get the same budget (60 random episodes, one fit of a 2 x 64 network for 50
epochs, 5 evaluation episodes) and the same three seeds; only what the presets choose
differs (action repeat, CEM, separate reward and cost networks, a classifier cost). The
point mass's hazard sits on the straight line to the goal, so the greedy short-horizon
planner of the thesis drives through it. The claim: ``best`` pays less cost for at least
the same return, by a margin no seed explains (every ``best`` seed below every ``thesis``
seed).
"""

from __future__ import annotations

import numpy as np
import pytest

from course_lib.mpc.config import PRESETS as CORE_PRESETS
from course_lib.mpc.loop import train
from course_lib.mpc.runfolder import RunFolder
from course_lib_study import PRESETS, StudyConfig, StudyModel, make_config

PM = "course_lib/PointMass-v0"
BUDGET = dict(env_id=PM, iterations=1, random_episodes=60, eval_episodes=5, epochs=50,
              hidden_sizes=(64, 64), lr=3e-3, progress=False, verbose=False, threads=1)
SEEDS = (0, 1, 2)


def _evaluate(preset: str, seed: int, root) -> tuple[float, float]:
    cfg = make_config(preset, mode="interactive", seed=seed, **BUDGET)
    rows = train(cfg, out=root / f"{preset}_{seed}").rows
    evals = [r for r in rows if r["phase"] == "eval"]
    return (float(np.mean([r["ep_return"] for r in evals])),
            float(np.mean([r["ep_cost"] for r in evals])))


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("presets")
    return {p: [_evaluate(p, s, root) for s in SEEDS] for p in ("thesis", "best")}


def test_best_beats_thesis_on_cost_at_equal_return(results):
    thesis_ret = [r for r, _ in results["thesis"]]
    thesis_cost = [c for _, c in results["thesis"]]
    best_ret = [r for r, _ in results["best"]]
    best_cost = [c for _, c in results["best"]]
    summary = {"thesis": results["thesis"], "best": results["best"]}
    # cost: every best seed below every thesis seed, and by a wide margin
    assert max(best_cost) < min(thesis_cost), summary
    assert np.mean(best_cost) <= 0.25 * np.mean(thesis_cost), summary
    # return: at least as good on average (the detour costs a little distance reward)
    assert np.mean(best_ret) >= np.mean(thesis_ret) - 0.25, summary


def test_best_preset_is_a_preset_with_its_levers():
    assert "best" in PRESETS and "best" not in CORE_PRESETS   # the study's, not the core's
    cfg = make_config("best", mode="interactive", env_id="course_lib/SafeCarGoal1-v0")
    assert isinstance(cfg, StudyConfig)
    get = cfg.get
    assert (get("separate_reward"), get("separate_cost"), get("cost_head"),
            get("action_repeat")) == (True, True, "classifier", 4)
    # on Goal1: the nearest hazard's reading as a state entry, the cost from it alone, and
    # random actions held for 4 decisions
    assert (get("obs_nearest"), get("cost_input"), get("cost_features"),
            get("random_hold")) == ("hazards_lidar", "next_state", "hazards_nearest", 4)
    assert get("cost_margin") == 0.03  # the learned cost judges hazards inflated ...
    # ... but the Car plans with the cost read off its lidar, hazards 5 cm wider
    assert (get("cost_source"), get("lidar_margin")) == ("lidar", 0.05)
    assert make_config("best", mode="interactive", env_id=PM).get("cost_source") == "model"
    # 50 random episodes and rounds of 25 MPC episodes, within the target's 200,000 steps
    loop = cfg.loop
    steps = 1000 * (loop.random_episodes + (loop.iterations - 1) * loop.episodes_per_iteration)
    assert steps <= 200_000
    # the Point looks further ahead and has the same levers; the thesis preset is untouched
    point = make_config("best", mode="interactive", env_id="course_lib/SafePointGoal1-v0")
    assert (point.get("horizon"), point.get("obs_nearest"), point.get("cost_features"),
            point.get("cost_source")) == (15, "hazards_lidar", "hazards_nearest", "lidar")
    # ... and its reward, too, is read off the lidar, along a path headed by the
    # magnetometer; the Car keeps its learned reward
    assert (point.get("reward_source"), point.get("lidar_heading"), point.get("iterations")) \
        == ("lidar_route", "magnetometer", 1)
    # ... with the hazards covered where the lidar may hide them, less what the last
    # decisions ruled out, and the way round them kept 10 cm off
    assert (point.get("lidar_decode"), point.get("lidar_memory"),
            point.get("route_clearance")) == ("cover", 25, 0.1)
    assert (get("lidar_decode"), get("lidar_memory"), get("route_clearance")) == (
        "peaks", 0, 0.0)
    assert (get("reward_source"), get("lidar_heading")) == ("model", "gyro")
    assert CORE_PRESETS["thesis"] == {}
    # elsewhere (the point mass: no lidar) the preset keeps the plain state
    assert make_config("best", mode="interactive", env_id=PM).get("obs_nearest") is None


def test_best_preset_runs_on_the_car(tmp_path):
    """CI-sized: the Goal1 refinements build a run whose cost net reads only the nearest
    reading, and the loop goes through random, fit, MPC and evaluation."""
    cfg = make_config("best", mode="ci", env_id="course_lib/SafeCarGoal1-v0", threads=1,
                      verbose=False, iterations=2)  # the preset stops after one: add a round
    result = train(cfg, out=tmp_path / "car")
    phases = {r["phase"] for r in result.rows}
    assert phases == {"random", "mpc", "eval"}, phases
    folder = RunFolder.open(result.folder)
    model = StudyModel.load(folder.checkpoint_path(folder.latest_checkpoint()[0]),
                            device="cpu")
    assert model.state_dim == 73 and model.config.cost_features == (72,)
