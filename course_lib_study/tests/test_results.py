"""The results page rebuilds from saved runs without rerunning them, and the committed
page is what its builder makes of the committed runs (`course_lib_study.reports`)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import course_lib
from course_lib.baselines import TRPOConfig, train_trpo
from course_lib.models import collect_random
from course_lib.mpc.config import make_config
from course_lib.mpc.loop import train
from course_lib.mpc.runfolder import atomic_write_json, read_progress
from course_lib_study import StudyConfig
from course_lib_study import make_config as study_config
from course_lib_study.fork import fork
from course_lib_study.reports.results import final_eval, lr_sweep, results_table, steps_to_reach
from course_lib_study.reports.results_page import (
    build_page,
    collect,
    page_commands,
    page_differences,
    page_text,
)
from course_lib_study.reports.study_page import (
    closed_loop_rows,
    continued_from,
    paired_rows,
    settings,
    target_lines,
)

ROOT = Path(__file__).resolve().parents[2]
HEADING = "## The study: what it takes to solve Goal1 safely"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    quiet = lambda line: None  # noqa: E731
    for name, extra in (("car_rs_s0", {}), ("car_rs_s1", {"seed": 1}),
                        ("car_rs_alg3_s0", {"replay_buffer": False})):
        cfg = make_config("fast", mode="ci", env_id="course_lib/PointMass-v0", threads=1, **extra)
        train(cfg, root / name, log=quiet)
    train_trpo(root / "trpo_s0", TRPOConfig(env_id="course_lib/PointMass-v0", total_steps=600,
                                            n_steps=200, batch_size=50), progress=False)
    env = course_lib.make("course_lib/PointMass-v0")
    data = collect_random(env, 400, seed=0, progress=False)
    curves = lr_sweep(data, [1e-2, 1e-4], 4, 2, epochs=2, hidden_sizes=(16,))
    atomic_write_json(root / "lr_sweep.json", {"curves": {str(k): v for k, v in curves.items()}})
    return root


def test_table_and_page_rebuild_from_saved_runs(runs, tmp_path):
    docs = tmp_path / "docs"
    copied = collect(runs, docs / "runs")
    assert {p.name for p in copied} >= {"car_rs_s0", "trpo_s0", "car_rs_alg3_s0"}
    assert not list((docs / "runs").rglob("*.pt"))  # checkpoints stay out of docs/
    page = build_page(docs / "runs", docs / "results.md", docs / "figures",
                      commands="python -m course_lib train ...")
    text = page.read_text()
    assert "| MPC-RS | 2 |" in text and "| random actions |" in text
    assert "TRPO (unconstrained, seed 0)" in text
    for fig in ("fig21_22_trpo", "fig23_no_replay_buffer", "fig24_25_lr_sweep",
                "fig26_replay_buffer", "fig27_28_mpc_rs"):
        assert (docs / "figures" / f"{fig}.png").stat().st_size > 1000
        assert f"figures/{fig}.png" in text
    assert "python -m course_lib train ..." in text
    # Rebuilding gives the same table (nothing is rerun, nothing random).
    again = build_page(docs / "runs", docs / "results2.md", docs / "figures").read_text()
    assert text.split("## Figures")[0] == again.split("## Figures")[0]


def test_final_eval_and_table(runs):
    f = final_eval(runs / "car_rs_s0")
    assert f["episodes"] >= 1 and f["env_steps"] > 0
    table = results_table({"X": [runs / "car_rs_s0"]})
    assert table.splitlines()[2].startswith("| X | 1 |")
    assert steps_to_reach(runs / "trpo_s0", "ep_return", 1e9) is None


def test_study_section_rebuilds_from_saved_study_files(runs, tmp_path):
    """The study's section: closed-loop rows per iteration, the probes, the lessons."""
    study = tmp_path / "study_src"
    quiet = lambda line: None  # noqa: E731
    cfg = study_config("best", mode="ci", env_id="course_lib/PointMass-v0", threads=1)
    train(cfg, study / "pm_best_s0", log=quiet)

    def forked(name, at, **changes):
        fork(study / "pm_best_s0", study / name, at, **changes)
        train(out=study / name, resume=True, log=quiet, config_class=StudyConfig)

    forked("pm_best_h3_s0", 1, horizon=3)
    # a fork that changes only the number of rounds: the same run continued
    forked("pm_best_more_s0", 2, iterations=3)
    # a fork that refits its model in another shape (an ensemble of 2)
    forked("pm_best_e2_s0", 1, refit=True, ensemble_size=2)
    (study / "planner_probe.jsonl").write_text(json.dumps(
        {"run": "runs/x", "iteration": 2, "set": {"cost_penalty": 10}, "episodes": [{}, {}],
         "ep_return_mean": 1.5,
         "ep_cost_mean": 2.0, "goals_mean": 0.5}) + "\n")
    ep = lambda r, c: {"ep_return": r, "ep_cost": c, "goals": 1, "plan_ms": 10.0}  # noqa: E731
    levers = [{"run": "runs/a", "iteration": 1, "set": {}, "episodes": [ep(2, 10), ep(4, 30)]},
              {"run": "runs/b", "iteration": 1, "set": {}, "episodes": [ep(6, 50), ep(6, 50)]},
              {"run": "runs/a", "iteration": 1, "set": {"horizon": 5},
               "episodes": [ep(1, 0), ep(1, 0)]},
              {"run": "runs/b", "iteration": 1, "set": {"horizon": 5},
               "episodes": [ep(3, 10), ep(3, 30)]}]
    (study / "levers.jsonl").write_text("".join(json.dumps(r) + "\n" for r in levers))
    (study / "levers_nearest.jsonl").write_text(json.dumps(levers[0]) + "\n")
    group = lambda n, r, c, s, v: {"episodes": n, "return": r, "cost": c,  # noqa: E731
                                   "share_near": s, "speed": v}
    (study / "stalls.jsonl").write_text(json.dumps(
        {"run": "near", "iteration": 2, "near": 0.85, "low": 10.0,
         "low_return": group(3, 4.5, 12.0, 0.7, 0.25), "others": group(0, None, None, None, None),
         "corr_return_share_near": -0.8}) + "\n")
    score = lambda r, p: {"recall": r, "precision": p}  # noqa: E731
    (study / "cost_models.json").write_text(json.dumps({
        "random_rows": 100, "onpolicy_rows": 50, "onpolicy_unsafe": 5,
        "lidar_rule_onpolicy": score(0.8, 1.0),
        "variants": [{"variant": "own net", "heldout_random": score(0.75, 0.8),
                      "heldout_random_episodes": score(0.05, 0.02),
                      "onpolicy": score(0.02, 0.09)}]}))
    (study / "foresight.jsonl").write_text(json.dumps({
        "model": "m, iteration 1", "data": "d, iteration 2 (MPC)", "entries": 3,
        "rows": [{"k": 2, "n": 3, "predicted_nearest": 0.9, "true_nearest": 0.95,
                  "share_predicted_inside": 0.25, "predicted_cost_sum": 0.5}]}) + "\n")
    (study / "lessons.md").write_text("### What it teaches\n\nA lesson.")
    docs = tmp_path / "docs"
    collect(runs, docs / "runs")
    collect(study, docs / "runs" / "study")
    assert (docs / "runs" / "study" / "planner_probe.jsonl").exists()
    text = build_page(docs / "runs", docs / "results.md", docs / "figures").read_text()
    assert HEADING in text
    rows = closed_loop_rows(docs / "runs" / "study" / "pm_best_s0")
    assert [r["iteration"] for r in rows] == [1, 2]
    assert "| pm_best_s0 |" in text and "separate_cost=True" in text
    # a fork shows only its own iterations, with what it changed
    at = text.index("| pm_best_h3_s0")
    fork_rows = text[at:].splitlines()[:2]
    assert "`pm_best_s0` after iteration 1" in fork_rows[0]
    assert "| horizon=3 (this row's evaluation is the source's) | 1 |" in fork_rows[0]
    assert fork_rows[1].startswith("|  |  | 2 |")
    refit = text[text.index("| pm_best_e2_s0"):].splitlines()[0]
    assert ("| ensemble_size=2 (this row's model is refitted in the new shape and evaluated "
            "on the source's episode seeds) | 1 |") in refit
    # the next round's MPC episodes (1 in the ci preset) measure the model of the row above
    assert rows[0]["next_mpc"]["episodes"] == 1 and "next_mpc" not in rows[1]
    assert re.search(r"\| 1: -?\d+\.\d\d / \d+\.\d \(\d+\) \|$", fork_rows[0])
    assert "| x, iteration 2 | cost_penalty=10 | 2 | 1.50 | 2.0 | 0.5 |" in text
    assert "A lesson." in text
    # the target summary: the continued run stands in for its source, the probe fork is out
    assert continued_from(study / "pm_best_more_s0") == "pm_best_s0"
    assert continued_from(study / "pm_best_h3_s0") is None
    assert continued_from(study / "pm_best_s0") is None
    # a run's model replayed on its own evaluation episodes under the preset as it is
    # now stands for a run of it; under another planner it does not
    replay = lambda run, changes: {"run": f"runs/study/{run}", "iteration": 2,  # noqa: E731
                                   "set": changes, "episode_seeds": "eval",
                                   "episodes": [ep(2, 1), ep(4, 3)]}
    (study / "levers_pm_eval.jsonl").write_text(
        json.dumps(replay("pm_best_s0", {})) + "\n"
        + json.dumps(replay("pm_best_more_s0", {})) + "\n"
        + json.dumps(replay("pm_best_s0", {"horizon": 3})) + "\n")
    replayed = "\n".join(target_lines([], {"course_lib/PointMass-v0": 2.5}, mode="ci",
                                       study=study))
    assert "`pm_best_s0`'s model under the preset as it is now" in replayed
    assert "return 3.00, cost 2.0" in replayed and "horizon=3" not in replayed
    assert "2 training seeds (the runs above, replayed): return 3.00 ± 0.00" in replayed
    assert "Target on the seeds' mean: met." in replayed
    (study / "levers_pm_eval.jsonl").unlink()
    target = "\n".join(target_lines(sorted(p for p in study.iterdir() if p.is_dir()),
                                     {"course_lib/PointMass-v0": -1e9}, mode="ci"))
    assert "* `pm_best_more_s0` (`pm_best_s0` continued unchanged) (PointMass-v0): " in target
    assert "`pm_best_s0`" not in target.replace("(`pm_best_s0` continued", "")
    assert "pm_best_h3_s0" not in target and "pm_best_e2_s0" not in target
    # paired forks: episode by episode against the source, on the same seeds
    src_rows = read_progress(study / "pm_best_s0")
    n_eval = sum(r["phase"] == "eval" and r["iteration"] == 1 for r in src_rows)
    n_mpc = sum(r["phase"] == "mpc" and r["iteration"] == 2 for r in src_rows)
    h3 = paired_rows(study / "pm_best_h3_s0", study / "pm_best_s0")
    assert [(r["iteration"], r["episodes"]) for r in h3][0] == (1, n_mpc)  # eval 1 shared
    e2 = paired_rows(study / "pm_best_e2_s0", study / "pm_best_s0")
    assert (e2[0]["iteration"], e2[0]["episodes"]) == (1, n_eval + n_mpc)
    mine = [r["ep_return"] for r in read_progress(study / "pm_best_e2_s0")
            if r["phase"] == "eval" and r["iteration"] == 1]
    theirs = [r["ep_return"] for r in src_rows if r["phase"] == "eval" and r["iteration"] == 1]
    assert e2[0]["ep_return"][1] == pytest.approx(np.mean(
        theirs + [r["ep_return"] for r in src_rows if r["phase"] == "mpc"
                  and r["iteration"] == 2]))
    assert e2[0]["ep_return"][2] == pytest.approx(e2[0]["ep_return"][0] - e2[0]["ep_return"][1])
    assert len(mine) == n_eval
    assert "### Paired forks: each change against its source" in text
    # the random phase of each run that has one (forks share their source's)
    rnd = [r for r in src_rows if r["phase"] == "random"]
    costs = [r["ep_cost"] for r in rnd]
    assert "### Exploration: what the random phase cost" in text
    assert (f"| pm_best_s0 | {cfg.study.random_hold} | off | {len(rnd)} | "
            f"{sum(r['ep_steps'] for r in rnd):,} | ") in text
    assert f"{np.mean(costs):.1f} ± {np.std(costs):.1f} (median {np.median(costs):.0f}) |" in text
    random_table = text[text.index("### Exploration"):].split("###")[1]
    assert "pm_best_h3_s0" not in random_table and "pm_best_e2_s0" not in random_table
    assert f"| pm_best_e2_s0 | ensemble_size=2 | 1 | {n_eval + n_mpc} | " in text
    hours = max(r["wall_s"] for r in read_progress(study / "pm_best_more_s0")) / 3600
    assert re.search(rf"after [\d,]+ env steps and {hours:.1f} h\. Target: return ≥ "
                     r"-1000000000 at cost ≤ 5 within 200,000 steps and 2 h: (met|not met)\.", target)
    assert "| own net | 0.75 / 0.80 | 0.05 / 0.02 | 0.02 / 0.09 |  |" in text
    assert "| 2 | 0.900 | 0.950 | 0.25 | 0.50 |" in text
    # seed means 3 and 6 (return), 20 and 50 (cost); horizon 5: 1 and 3, 0 and 20
    assert "| none (the preset) | 2 x 2 | 4.50 ± 1.50 | 35.0 ± 15.0 (40) |" in text
    assert "| horizon=5 | 2 x 2 | 2.00 ± 1.00 | 10.0 ± 10.0 (5) | 1.0 ± 0.0 | -2.50 | -25.0 |" \
        in text
    assert "separate_reward=True" in settings(cfg.to_dict())
    # a second group of lever models gets its own table; the stalls table shows both groups
    assert "### Planner levers over 1 training seeds' models: the nearest-reading" in text
    assert "| near (2) | 3 | 4.5 / 12.0 | 0.70 / 0.25 | 0 | – | – | -0.80 |" in text


def test_the_committed_page_rebuilds_from_the_committed_runs(tmp_path):
    """docs/results.md is what ``python -m course_lib_study page`` makes of docs/runs/ (both
    in git): a run the page quotes but the repository lacks, or a page not rebuilt after a
    run changed, fails here. Only the line naming the commit may differ. The figures go to
    a temporary folder, so the committed ones stay as they are."""
    docs = ROOT / "docs"
    if not (docs / "runs").is_dir():
        pytest.fail("docs/runs/ is missing: the page's runs must be committed with it")
    text = page_text(docs / "runs", docs / "results.md", docs / "figures", page_commands(),
                     save_figures_in=tmp_path)
    assert "](figures/fig26_replay_buffer.png)" in text
    assert (tmp_path / "fig26_replay_buffer.png").stat().st_size > 1000
    assert page_differences(docs / "results.md", text) == []


def test_page_command_checks_without_writing(runs, tmp_path, capsys):
    """``page --check`` compares and writes nothing; ``page`` writes the page."""
    from course_lib_study.cli import main

    docs = tmp_path / "docs"
    collect(runs, docs / "runs")
    assert main(["page", "--root", str(tmp_path), "--check"]) == 1  # no page yet
    assert not (docs / "results.md").exists() and not (docs / "figures").exists()
    assert main(["page", "--root", str(tmp_path)]) == 0
    assert (docs / "figures" / "fig27_28_mpc_rs.png").exists()
    capsys.readouterr()
    assert main(["page", "--root", str(tmp_path), "--check"]) == 0
    assert "up to date" in capsys.readouterr().out
    page = docs / "results.md"
    page.write_text(page.read_text().replace("| MPC-RS | 2 |", "| MPC-RS | 3 |"))
    assert main(["page", "--root", str(tmp_path), "--check"]) == 1
    assert "+| MPC-RS | 2 |" in capsys.readouterr().out


def test_pages_read_every_form_of_a_runs_config():
    """A run's config.json of the flat form (committed runs), of a core run and of a study
    run reads as one `StudyConfig`, so every table reads settings by their flat names."""
    from course_lib_study.reports.runs import as_study_config, flat_settings, run_config

    flat = run_config(ROOT / "docs" / "runs" / "car_rs_s0")
    assert flat.plan.planner == "rs" and flat.study.random_hold == 1
    core = make_config("fast", mode="ci", planner="cem", horizon=7)
    assert as_study_config(core.to_dict()).plan.horizon == 7
    best = study_config("best", mode="ci")
    assert as_study_config(best.to_dict()) == best and as_study_config(best) is best
    assert flat_settings(best)["hidden_sizes"] == [64, 64]  # as config.json holds it
