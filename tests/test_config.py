"""COURSE_LIB_MODE: the four modes, and that only `interactive` builds live widgets."""

import pytest

from course_lib import modes
from course_lib.lessons.widgets import IntSlider, interactive_plot


def test_modes(monkeypatch):
    for mode in modes.MODES:
        monkeypatch.setenv("COURSE_LIB_MODE", mode)
        assert modes.mode() == mode
    monkeypatch.setenv("COURSE_LIB_MODE", "fast")
    with pytest.raises(ValueError, match="COURSE_LIB_MODE: got 'fast'"):
        modes.mode()


@pytest.mark.parametrize("mode", ["batch", "grade"])
def test_headless_modes_run_a_widget_once_with_its_defaults(mode):
    calls = []
    handle = interactive_plot(lambda k: calls.append(k), mode=mode, k=IntSlider(7, 1, 10))
    assert calls == [7] and handle.widget is None
