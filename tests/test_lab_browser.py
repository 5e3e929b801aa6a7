"""The notebooks as a student meets them: JupyterLab in a real browser (Debian's Chromium,
headless, driven by Playwright), started the way ``./course.sh lab`` starts it.

One JupyterLab server serves a copy of notebooks/ (so nothing is written into the
repository) with ``COURSE_LIB_MODE=ci`` in its environment: tiny budgets, live widgets.
Each notebook is opened, run with Run > Run All Cells, and saved; the saved file must hold
no error, every code cell must have run, and it must stay small (recordings are linked,
not embedded), and every formula must typeset. On top: the widgets render, moving a slider in 02 and in 08 changes the
figure, the recorded 3D view of 00 and 07 shows the red car and the green goal, and 02
reopened on a fresh kernel logs no "widget model not found". All notebooks take about
three to five minutes on a busy 2-core machine.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium")
try:
    from playwright.sync_api import sync_playwright
except ImportError:  # pragma: no cover - the dev extra installs it
    sync_playwright = None

pytestmark = [
    pytest.mark.browser, pytest.mark.slow,
    pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed "
                       "(apt-get install chromium; .ci/run installs it)"),
    pytest.mark.skipif(sync_playwright is None, reason="playwright is not installed "
                       "(pip install -e '.[dev]')"),
]
NOTEBOOKS = sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
RUN_ALL_S = 150          # one notebook's Run All in ci mode (about 5-40 s on 2 busy cores)
TOKEN = "course-lib-browser-test"
# The test's own JupyterLab user settings: every cell in the page (so all prompts can be
# read) and no network calls for news.
USER_SETTINGS = {
    "@jupyterlab/notebook-extension/tracker.jupyterlab-settings": {"windowingMode": "none"},
    "@jupyterlab/apputils-extension/notification.jupyterlab-settings":
        {"fetchNews": "false", "checkForUpdates": False},
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def api(base: str, path: str, method: str = "GET"):
    req = urllib.request.Request(f"{base}{path}", method=method,
                                 headers={"Authorization": f"token {TOKEN}"})
    with urllib.request.urlopen(req, timeout=10) as resp:
        body = resp.read()
    return json.loads(body) if body else None


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A JupyterLab server on a copy of notebooks/, as ``./course.sh lab`` starts it."""
    from course_lib.lessons.lab import install_settings, lab_command

    home = tmp_path_factory.mktemp("lab")
    nbdir = home / "notebooks"
    shutil.copytree(ROOT / "notebooks", nbdir, ignore=shutil.ignore_patterns("runs", ".*"))
    settings = home / "settings"
    for name, values in USER_SETTINGS.items():
        (settings / name).parent.mkdir(parents=True, exist_ok=True)
        (settings / name).write_text(json.dumps(values))
    port = free_port()
    env = {**os.environ, "COURSE_LIB_MODE": "ci", "COURSE_LIB_VIEW": "static",
           "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONPATH": str(ROOT),
           "JUPYTERLAB_SETTINGS_DIR": str(settings),
           "JUPYTERLAB_WORKSPACES_DIR": str(home / "workspaces"),
           "JUPYTER_RUNTIME_DIR": str(home / "runtime"), "JUPYTER_CONFIG_DIR": str(home / "config")}
    install_settings()  # what ./course.sh lab does before starting JupyterLab
    cmd = lab_command([f"--port={port}", "--ip=127.0.0.1", "--no-browser",
                       f"--ServerApp.token={TOKEN}", "--ServerApp.port_retries=0"],
                      notebook_dir=nbdir)
    log = open(home / "server.log", "w")
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=home)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while True:
        try:
            api(base, "/api/status")
            break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                pytest.fail("JupyterLab did not start:\n" + (home / "server.log").read_text()[-3000:])
            time.sleep(0.5)
    try:
        yield {"base": base, "dir": nbdir, "log": home / "server.log"}
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                               args=["--enable-unsafe-swiftshader", "--no-sandbox"])
        yield b
        b.close()


def shut_down_kernels(lab) -> None:
    for session in api(lab["base"], "/api/sessions"):
        api(lab["base"], f"/api/kernels/{session['kernel']['id']}", method="DELETE")


def open_notebook(browser, lab, name: str):
    page = browser.new_page(viewport={"width": 1280, "height": 1000})
    messages: list[str] = []
    page.on("console", lambda msg: messages.append(f"{msg.type}: {msg.text}"))
    # ?reset: a fresh workspace, so only this notebook is open (not the ones before it)
    page.goto(f"{lab['base']}/lab/tree/{name}?reset&token={TOKEN}", timeout=90_000)
    page.locator(".jp-Notebook .jp-Cell").first.wait_for(timeout=90_000)
    page.locator(".jp-StatusBar-TextItem", has_text="| Idle").first.wait_for(timeout=90_000)
    return page, messages


def prompts(page) -> list[str]:
    return page.locator(".jp-CodeCell .jp-InputPrompt").all_inner_texts()


def run_all(page) -> float:
    """Run > Run All Cells; wait until no cell is pending. Returns the seconds it took."""
    start = time.monotonic()
    page.locator(".lm-MenuBar-itemLabel", has_text="Run").first.click()
    page.locator(".lm-Menu-itemLabel", has_text="Run All Cells").first.click()
    started, calm = False, 0
    while calm < 3:  # once started: three looks in a row with nothing running or waiting
        if time.monotonic() - start > RUN_ALL_S:
            pytest.fail(f"Run All still busy after {RUN_ALL_S} s: prompts {prompts(page)}")
        time.sleep(0.5 if not started else 1.0)
        now = prompts(page)
        started = started or any(p.strip("[]: ") for p in now)
        calm = calm + 1 if started and not any("*" in p for p in now) else 0
    return time.monotonic() - start


def save(page, path: Path) -> dict:
    before = path.stat().st_mtime_ns
    page.keyboard.press("Control+s")
    deadline = time.monotonic() + 30
    while path.stat().st_mtime_ns == before:
        assert time.monotonic() < deadline, "the notebook was not saved"
        time.sleep(0.3)
    time.sleep(0.5)
    return json.loads(path.read_text(encoding="utf-8"))


def figure_sources(page, cell) -> list[str]:
    return cell.locator(".jp-OutputArea img").evaluate_all("els => els.map(e => e.src)")


def wait_for_change(get, old, what: str, timeout_s: float = 60):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        new = get()
        if new and new != old:
            return new
        time.sleep(0.5)
    pytest.fail(f"{what} did not change")


def move_first_slider(cell, steps: int = 3) -> None:
    handle = cell.locator(".widget-slider .noUi-handle").first
    handle.focus()
    for _ in range(steps):
        handle.press("ArrowRight")


def car_and_goal(png: bytes) -> tuple[int, int]:
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    red = (r > 120) & (g < 0.45 * r) & (b < 0.45 * r)
    green = (g > 120) & (g > r + 50) & (g > b + 50)
    return int(red.sum()), int(green.sum())


@pytest.mark.timeout(RUN_ALL_S + 150)
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_run_all_in_jupyterlab(browser, lab, name):
    page, messages = open_notebook(browser, lab, name)
    try:
        seconds = run_all(page)
        saved = save(page, lab["dir"] / name)
        code = [c for c in saved["cells"] if c["cell_type"] == "code"]
        errors = [o for c in code for o in c["outputs"] if o["output_type"] == "error"]
        assert not errors, f"{name}: {errors[0]['ename']}: {errors[0]['evalue']}"
        missing = [i for i, c in enumerate(code) if c.get("execution_count") is None]
        assert not missing, f"{name}: code cells {missing} did not run"
        size = (lab["dir"] / name).stat().st_size
        assert size < 600_000, f"{name}: saved notebook of {size} bytes (a recording embedded?)"
        page_text = page.locator(".jp-Notebook").inner_text()
        assert "Error displaying widget" not in page_text
        if any("$$" in "".join(c["source"]) for c in saved["cells"] if c["cell_type"] == "markdown"):
            assert page.locator(".jp-MarkdownCell mjx-container").count() > 0, "no formula typeset"
        assert page.locator("mjx-merror").count() == 0, "a formula MathJax cannot typeset"
        if any("interactive_plot(" in "".join(c["source"]) for c in code):
            assert page.locator(".jp-Notebook .widget-slider, .jp-Notebook .widget-button, "
                                ".jp-Notebook .widget-dropdown").count() > 0, "no widget rendered"
        if name[:2] in ("00", "07"):
            frame = page.locator("iframe[title='3D recording']").first
            frame.scroll_into_view_if_needed()
            deadline = time.monotonic() + 30
            while True:  # the page parses ~1 MB of scene, then WebGL draws it
                red, green = car_and_goal(frame.screenshot())
                if (red > 50 and green > 200) or time.monotonic() > deadline:
                    break
                time.sleep(1.0)
            assert red > 50 and green > 200, f"3D view blank? red {red} px, green {green} px"
        if name[:2] in ("02", "08"):
            needle = "interactive_plot(show_decision" if name[:2] == "02" else "interactive_plot(plan_on"
            cell = page.locator(".jp-CodeCell", has_text=needle).first
            cell.scroll_into_view_if_needed()
            before = figure_sources(page, cell)
            assert before, f"{name}: the widget drew no figure"
            move_first_slider(cell)
            if name[:2] == "08":
                cell.locator(".widget-button", has_text="Run").click()
            wait_for_change(lambda: figure_sources(page, cell), before, f"{name}: the figure")
        print(f"{name}: Run All {seconds:.0f} s in JupyterLab, saved {size / 1000:.0f} kB")
    finally:
        page.close()
        shut_down_kernels(lab)
    assert not [m for m in messages if "model not found" in m]


@pytest.mark.timeout(120)
def test_a_saved_notebook_reopens_without_widget_errors(browser, lab):
    """02 was saved after running (above); its kernel is gone. Reopened, the widgets come
    back from the saved widget state instead of failing one by one."""
    path = lab["dir"] / "02_mpc_random_shooting.ipynb"
    saved = json.loads(path.read_text(encoding="utf-8"))
    if not any(c.get("execution_count") for c in saved["cells"] if c["cell_type"] == "code"):
        pytest.skip("02 has not been run in this session")
    assert "widgets" in saved["metadata"], "the widget state was not saved with the notebook"
    page, messages = open_notebook(browser, lab, path.name)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # until the widgets are back, or have failed
            bad = [m for m in messages if "model not found" in m]
            if bad or page.locator(".jp-Notebook .widget-slider").count():
                break
            time.sleep(0.5)
        time.sleep(2)
        bad = [m for m in messages if "model not found" in m]
        assert not bad, f"{len(bad)} console errors, e.g. {bad[0]}"
        assert page.locator(".jp-Notebook .widget-slider").count(), "the sliders did not come back"
    finally:
        page.close()
        shut_down_kernels(lab)
