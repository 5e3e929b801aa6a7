"""The notebooks: committed clean, built to the course's pattern, and run top to bottom.

Each notebook runs under papermill in its own process with ``COURSE_LIB_MODE=ci`` (tiny
budgets, no live 3D server), in a temporary working directory (what a notebook writes into
its ``runs/`` folder lands there), with ``SEED`` injected
as a papermill parameter so the parameters cell is exercised too, and ``MPLBACKEND=Agg``.
Every notebook starts with ``%matplotlib inline``, which is just as headless but renders each
displayed figure to PNG, so a figure that cannot be drawn fails here (with Agg alone IPython
would show a figure as its text repr and never draw it).
Torch and BLAS get one thread each: on a shared 2-core machine two threads per process
fight each other and training becomes several times slower.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = (
    "00_setup_check.ipynb",
    "01_cmdp.ipynb",
    "02_mpc_random_shooting.ipynb",
    "03_cross_entropy_method.ipynb",
    "04_safe_exploration.ipynb",
    "05_model_based_vs_model_free.ipynb",
    "06_neural_network_dynamics.ipynb",
    "07_safety_gym_car.ipynb",
    "08_mpc_on_the_car.ipynb",
    "09_future_work.ipynb",
)
PER_NOTEBOOK_S = 120      # the target is well under a minute each; this is the hard stop
PER_CELL_S = 90


def _load(name: str) -> dict:
    return json.loads((NOTEBOOK_DIR / name).read_text(encoding="utf-8"))


def _source(cell: dict) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def test_the_notebook_set_is_complete():
    found = sorted(p.name for p in NOTEBOOK_DIR.glob("*.ipynb"))
    assert found == sorted(NOTEBOOKS), f"notebooks/ holds {found}"


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_committed_without_outputs(name):
    """Outputs, execution counts and widget state must never be committed (nbstripout)."""
    nb = _load(name)
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            assert cell.get("outputs") == [], f"{name} cell {i} has outputs"
            assert cell.get("execution_count") is None, f"{name} cell {i} has an execution count"
    assert "widgets" not in nb.get("metadata", {}), f"{name} keeps widget state in its metadata"


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_follows_the_lesson_pattern(name):
    """A title, what you will learn, the thesis sections, a tagged parameters cell holding
    only assignments, questions, and (for chapters with an exercise) the grader cell."""
    nb = _load(name)
    cells = nb["cells"]
    first = _source(cells[0])
    assert cells[0]["cell_type"] == "markdown" and first.startswith("# "), "no title"
    assert "What you will learn" in first and "Thesis sections" in first
    tagged = [c for c in cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(tagged) == 1, "expected exactly one cell tagged 'parameters'"
    lines = [ln for ln in _source(tagged[0]).splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines and all("=" in ln.split("#")[0] for ln in lines), "parameters: assignments only"
    comments = [ln.split("#", 1)[1] for ln in lines if "#" in ln]
    assert not any("=" in c for c in comments), "papermill cannot parse '=' in a comment there"
    assert any(ln.startswith("SEED =") for ln in lines), "every notebook takes a SEED"
    text = "\n".join(_source(c) for c in cells)
    assert "## Check your understanding" in text
    code = "\n".join(_source(c) for c in cells if c["cell_type"] == "code")
    assert "input(" not in code, "nothing may wait for input"
    assert "course_lib" in code
    if name[:2] in {"01", "02", "03", "04", "05", "06", "08"}:
        assert "grade_exercise(" in _source(cells[-1]), "the last cell grades the exercise"


def _run(name: str, out: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COURSE_LIB_MODE": "ci", "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "COURSE_LIB_VIEW": "static", "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "papermill", str(NOTEBOOK_DIR / name), str(out),
           "-p", "SEED", "1", "-k", "python3", "--cwd", str(out.parent),
           "--no-progress-bar", "--execution-timeout", str(PER_CELL_S), "--log-level", "WARNING"]
    return subprocess.run(cmd, env=env, capture_output=True, text=True,
                          timeout=PER_NOTEBOOK_S, cwd=ROOT)


@pytest.mark.slow
@pytest.mark.timeout(PER_NOTEBOOK_S + 30)
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_runs_top_to_bottom_in_ci_mode(name, tmp_path):
    start = time.perf_counter()
    proc = _run(name, tmp_path / name)
    elapsed = time.perf_counter() - start
    assert proc.returncode == 0, f"{name} failed after {elapsed:.0f} s:\n{proc.stderr[-6000:]}"
    executed = json.loads((tmp_path / name).read_text(encoding="utf-8"))
    errors = [o for c in executed["cells"] if c["cell_type"] == "code"
              for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, f"{name}: {errors[0].get('ename')}: {errors[0].get('evalue')}"
    images = sum("image/png" in o.get("data", {}) for c in executed["cells"]
                 if c["cell_type"] == "code" for o in c.get("outputs", []))
    assert images >= 1 or name.startswith("00"), f"{name} drew no figure"
    print(f"{name}: {elapsed:.1f} s, {images} figures")


# ----------------------------------------------------------------------------- widgets
@pytest.mark.parametrize("mode", ["batch", "grade"])
def test_widgets_head_less_call_once_with_defaults_and_build_nothing(mode):
    from course_lib.lessons.widgets import Choice, IntSlider, LogSlider, interactive_plot

    calls = []
    handle = interactive_plot(lambda h, k, rule, fixed: calls.append((h, k, rule, fixed)),
                              mode=mode, h=IntSlider(5, 1, 20), k=LogSlider(100, 10, 1000, integer=True),
                              rule=Choice("penalty", ["penalty", "lowest_cost"]), fixed=3)
    assert calls == [(5, 100, "penalty", 3)]
    assert handle.widget is None and handle.calls == 1


def test_widgets_in_ci_mode_are_live_for_a_browser_test():
    from course_lib.lessons.widgets import IntSlider, interactive_plot

    seen = []
    handle = interactive_plot(lambda a: seen.append(a), mode="ci", a=IntSlider(2, 0, 9))
    handle.widget.children[0].children[0].value = 4
    assert seen == [2, 4]


def test_a_run_button_is_disabled_while_working_and_drops_a_click_that_changes_nothing():
    from course_lib.lessons.widgets import IntSlider, interactive_plot

    states, made = [], []

    def work(h):
        button = made[0].widget.children[0].children[1] if made else None
        states.append((h, button and button.disabled, button and button.description))

    handle = interactive_plot(work, manual=True, mode="interactive", h=IntSlider(5, 1, 9))
    made.append(handle)
    slider, button = handle.widget.children[0].children
    assert states == [(5, None, None)] and not button.disabled
    button.click()                       # the same settings: the figure shown is already this
    assert handle.calls == 1
    slider.value = 7
    assert handle.calls == 1             # manual: moving a knob does not run
    button.click()
    assert handle.calls == 2 and states[-1] == (7, True, "working...")
    assert not button.disabled and button.description == "Run"


def test_widgets_in_interactive_mode_redraw_when_a_control_moves():
    from course_lib.lessons.widgets import FloatSlider, IntSlider, interactive_plot

    seen = []
    handle = interactive_plot(lambda a, b: seen.append((a, b)), mode="interactive",
                              a=IntSlider(2, 0, 9), b=FloatSlider(0.5, 0.0, 1.0, 0.1))
    assert seen == [(2, 0.5)]                      # drawn once at once, with the defaults
    slider = handle.widget.children[0].children[0]
    slider.value = 7
    assert seen[-1] == (7, 0.5) and handle.calls == 2


def test_widget_controls_reject_bad_ranges():
    from course_lib.lessons.widgets import Choice, IntSlider, LogSlider, interactive_plot

    with pytest.raises(ValueError, match="value"):
        IntSlider(30, 1, 20)
    with pytest.raises(ValueError, match="value"):
        LogSlider(1e-3, 0.0, 1.0)
    with pytest.raises(ValueError, match="value"):
        Choice("adam", ["sgd"])
    with pytest.raises(ValueError, match="fn"):
        interactive_plot(3, mode="ci")


def test_by_mode_prefers_an_explicit_value(monkeypatch):
    from course_lib import lessons

    monkeypatch.setenv("COURSE_LIB_MODE", "ci")
    assert lessons.by_mode(1, 100) == 1 and lessons.by_mode(1, 100, value=7) == 7
    monkeypatch.setenv("COURSE_LIB_MODE", "interactive")
    assert lessons.by_mode(1, 100) == 100


# ----------------------------------------------------------------------------- lesson helpers
def test_text_progress_leaves_one_finished_line_and_hides_nested_bars(capsys):
    from course_lib.lessons import text_progress

    text_progress()
    try:
        from tqdm.auto import tqdm

        for _ in tqdm(range(3), desc="outer step"):
            for _ in tqdm(range(2), desc="inner step"):
                pass
    finally:
        text_progress(False)
    out = capsys.readouterr().out
    assert "outer step: 100%" in out and "3/3" in out
    assert "inner step" not in out
    from tqdm.auto import tqdm as restored
    assert restored.__module__.startswith("tqdm")


def test_runs_folder_is_beside_the_notebook_and_out_of_git(tmp_path, monkeypatch):
    from course_lib import lessons

    monkeypatch.chdir(tmp_path)
    folder = lessons.runs_folder("08")
    assert folder.is_dir() and folder.resolve() == (tmp_path / "runs" / "08").resolve()
    assert (tmp_path / "runs" / ".gitignore").read_text().strip().endswith("*")


def test_cached_run_trains_once_and_then_reads_the_run_back(tmp_path):
    from course_lib.lessons.car import cached_run
    from course_lib.mpc import make_config

    config = make_config("fast", mode="ci", env_id="course_lib/PointMass-v0", iterations=1,
                         random_episodes=2, eval_episodes=1, progress=False, verbose=False)
    first = cached_run(config, tmp_path, "pm")
    stamp = (first.folder / "progress.csv").stat().st_mtime_ns
    again = cached_run(config.replace(progress=True), tmp_path, "pm")  # progress: same run
    assert again.folder == first.folder and again.summary == first.summary
    assert (again.folder / "progress.csv").stat().st_mtime_ns == stamp, "trained again"
    other = cached_run(config.replace(seed=1), tmp_path, "pm")
    assert other.folder != first.folder


def test_model_cache_trains_once_per_learning_rate_and_seed(tmp_path):
    import torch

    from course_lib.envs.point_mass import PointMassEnv
    from course_lib.lessons.car import ModelCache
    from course_lib.models import ModelConfig, collect_random

    data = collect_random(PointMassEnv(), 300, seed=0, progress=False)
    config = ModelConfig(hidden_sizes=(16,), epochs=2, device="cpu")
    cache = ModelCache(data, 4, 2, config, tmp_path / "models")
    model, curve, source = cache.get(1e-3, seed=0, progress=False)
    assert source == "trained" and len(curve["test_loss"]) == 2
    assert cache.get(1e-3, seed=0)[2] == "memory"
    fresh = ModelCache(data, 4, 2, config, tmp_path / "models")   # a restarted kernel
    again, _, source = fresh.get(1e-3, seed=0)
    assert source == "disk" and fresh.trained == 0
    for a, b in zip(model.parameters(), again.parameters(), strict=True):
        assert torch.equal(a, b)
    assert fresh.get(1e-2, seed=0, progress=False)[2] == "trained"
    assert fresh.get(1e-3, seed=1, progress=False)[2] == "trained" and fresh.trained == 2
    other = collect_random(PointMassEnv(), 300, seed=1, progress=False)
    assert ModelCache(other, 4, 2, config, tmp_path / "models").get(1e-3)[2] == "trained"
    with pytest.raises(ValueError, match="lr"):
        cache.get(0.0)


def test_drive_plans_with_the_given_h_and_k_and_draws_the_path():
    import course_lib
    from course_lib.lessons.car import drive, plot_drive
    from course_lib.models import DynamicsModel, ModelConfig

    car = course_lib.make("course_lib/SafeCarGoal1-v0")
    model = DynamicsModel(72, 2, ModelConfig(hidden_sizes=(16,), device="cpu", seed=0))
    d = drive(car, model, horizon=3, samples=20, steps=12, seed=0)
    assert d.path.shape == (13, 2) and d.rewards.shape == d.costs.shape == (12,)
    assert d.plan_ms > 0
    again = drive(car, model, horizon=3, samples=20, steps=12, seed=0)
    assert (again.path == d.path).all(), "the same seed must drive the same path"
    fig = plot_drive(d, "H=3, K=20")
    assert len(fig.axes) >= 2 and "return" in fig.axes[1].get_title()


def test_a_linked_recording_keeps_the_scene_in_a_file(tmp_path, monkeypatch):
    import course_lib
    from course_lib.viz import record_episode

    monkeypatch.chdir(tmp_path)
    rec = record_episode(course_lib.make("course_lib/SafeCarGoal1-v0"), "random", steps=30, seed=0)
    out = rec.link(Path("runs") / "07" / "episode.html", height=300)
    page = tmp_path / "runs" / "07" / "episode.html"
    assert page.read_text(encoding="utf-8") == rec.html
    assert 'src="runs/07/episode.html"' in out.data and "height:300px" in out.data
    assert len(out.data) < 2_000 < rec.size_bytes      # a link, not the scene
    with pytest.raises(ValueError, match="path"):
        rec.link("episode.txt")


def test_the_lab_launcher_adds_allow_root_for_root_and_saves_widget_state(tmp_path):
    from course_lib.lessons.lab import install_settings, lab_command

    as_root = lab_command(["--port=9999"], root=True)
    assert as_root[-2:] == ["--port=9999", "--allow-root"] and "notebooks" in as_root[3]
    assert "--allow-root" not in lab_command(["--port=9999"], root=False)
    assert lab_command(["--allow-root"], root=True).count("--allow-root") == 1
    path = install_settings(prefix=str(tmp_path))
    saved = json.loads(path.read_text())
    assert saved["@jupyter-widgets/jupyterlab-manager:plugin"]["saveState"] is True
    assert path.parent.name == "overrides.d" and path.parents[1].name == "settings"
    stamp = path.stat().st_mtime_ns
    install_settings(prefix=str(tmp_path))
    assert path.stat().st_mtime_ns == stamp, "rewritten although unchanged"
