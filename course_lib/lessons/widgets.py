"""ipywidgets controls over pure library functions, for the notebooks: a knob of the thesis
(the threshold d of 1.1, the horizon H and samples K of 1.4, the learning rate of 3.5)
becomes a slider over a function that returns a figure::

    from course_lib.lessons.widgets import IntSlider, LogSlider, interactive_plot
    interactive_plot(show_decision, horizon=IntSlider(20, 1, 40), samples=LogSlider(100, 10, 1000))

The controls are descriptions (default and range): under ``COURSE_LIB_MODE=interactive``
and ``ci`` they become sliders (ci only shrinks the budgets, so a browser test can move
them), and the function runs at once and again when a control is released
(``manual=True``: when "Run" is pressed; the button is disabled while the work runs, and a
click that changes no setting is dropped, so clicks made during a long run do not queue up
runs behind it); under ``batch`` or ``grade`` (papermill, nbconvert, the graders) it runs
once with the defaults and builds no widget.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from matplotlib.figure import Figure

from course_lib import modes
from course_lib.validation import check_choice, check_int, check_number


@dataclass(frozen=True)
class IntSlider:
    """An integer knob: ``value`` (the default) in [min, max] by ``step``."""

    value: int
    min: int
    max: int
    step: int = 1
    description: str | None = None

    def __post_init__(self) -> None:
        for name in ("value", "min", "max", "step"):
            check_int(name, getattr(self, name), None)
        if self.step < 1 or not self.min <= self.value <= self.max:
            raise ValueError(f"value: got {self.value!r}, expected min <= value <= max "
                             f"({self.min}..{self.max}) and step >= 1")

    def widget(self, name: str):
        import ipywidgets

        return ipywidgets.IntSlider(value=self.value, min=self.min, max=self.max,
                                    step=self.step, description=self.description or name,
                                    continuous_update=False)


@dataclass(frozen=True)
class FloatSlider:
    """A real knob: ``value`` (the default) in [min, max] by ``step``."""

    value: float
    min: float
    max: float
    step: float = 0.01
    description: str | None = None

    def __post_init__(self) -> None:
        for name in ("value", "min", "max", "step"):
            check_number(name, getattr(self, name))
        if self.step <= 0 or not self.min <= self.value <= self.max:
            raise ValueError(f"value: got {self.value!r}, expected min <= value <= max "
                             f"({self.min}..{self.max}) and step > 0")

    def widget(self, name: str):
        import ipywidgets

        return ipywidgets.FloatSlider(value=self.value, min=self.min, max=self.max,
                                      step=self.step, description=self.description or name,
                                      continuous_update=False, readout_format=".3g")


@dataclass(frozen=True)
class LogSlider:
    """A knob that spans orders of magnitude (a learning rate, the samples K): ``value`` in
    [min, max], moved in steps of ``10 ** step``; ``integer=True`` rounds the value."""

    value: float
    min: float
    max: float
    step: float = 0.25
    integer: bool = False
    description: str | None = None

    def __post_init__(self) -> None:
        for name in ("value", "min", "max", "step"):
            check_number(name, getattr(self, name))
        if self.min <= 0 or self.step <= 0 or not self.min <= self.value <= self.max:
            raise ValueError(f"value: got {self.value!r}, expected 0 < min <= value <= max "
                             f"({self.min}..{self.max}) and step > 0")

    @property
    def default(self):
        return int(round(self.value)) if self.integer else self.value

    def convert(self, raw: float):
        return int(round(raw)) if self.integer else float(raw)

    def widget(self, name: str):
        import ipywidgets

        return ipywidgets.FloatLogSlider(
            value=self.value, base=10, min=math.log10(self.min), max=math.log10(self.max),
            step=self.step, description=self.description or name, continuous_update=False,
            readout_format=".0f" if self.integer else ".2g")


@dataclass(frozen=True)
class Choice:
    """One of a few named options (an activation, a planner): ``value`` is the default."""

    value: object
    options: Sequence
    description: str | None = None

    def __post_init__(self) -> None:
        if self.value not in list(self.options):
            raise ValueError(f"value: got {self.value!r}, expected one of {list(self.options)}")

    def widget(self, name: str):
        import ipywidgets

        return ipywidgets.Dropdown(value=self.value, options=list(self.options),
                                   description=self.description or name)


@dataclass(frozen=True)
class Toggle:
    """An on / off knob (replay buffer or not)."""

    value: bool
    description: str | None = None

    def widget(self, name: str):
        import ipywidgets

        return ipywidgets.Checkbox(value=bool(self.value), description=self.description or name)


CONTROLS = (IntSlider, FloatSlider, LogSlider, Choice, Toggle)
WIDGET_MODES = ("interactive", "ci")  # the modes that build live widgets


def default_of(control):
    """The value a control starts at (a plain value is its own default)."""
    if isinstance(control, LogSlider):
        return control.default
    if isinstance(control, CONTROLS):
        return control.value
    return control


def defaults(**controls) -> dict:
    """The keyword arguments a call with every control at its default would get."""
    return {name: default_of(c) for name, c in controls.items()}


def show(result) -> None:
    """Display what a lesson function returned (nothing for None); a figure pyplot owns is
    closed afterwards, so it is not shown twice."""
    if result is None:
        return
    from IPython.display import display

    display(result)
    if isinstance(result, Figure):
        import matplotlib.pyplot as plt

        if plt.fignum_exists(getattr(result, "number", -1)):
            plt.close(result)


class Interactive:
    """The handle `interactive_plot` returns: the last ``result``, the ``kwargs`` it was
    called with and, in interactive mode, the ``widget`` (already displayed)."""

    def __init__(self, fn: Callable, widget=None):
        self.fn, self.widget = fn, widget
        self.result, self.kwargs, self.calls = None, {}, 0

    def run(self, **kwargs):
        self.kwargs, self.calls = dict(kwargs), self.calls + 1
        self.result = self.fn(**kwargs)
        return self.result

    def _ipython_display_(self) -> None:
        """Everything was displayed when it was made; showing the handle adds nothing."""

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.kwargs.items())
        return f"<interactive {getattr(self.fn, '__name__', 'fn')}({args}), {self.calls} call(s)>"


def interactive_plot(fn: Callable, *, manual: bool = False, mode: str | None = None,
                     **controls) -> Interactive:
    """Run ``fn(**kwargs)`` under sliders built from ``controls`` (module doc); arguments
    that are not controls pass unchanged; ``mode`` overrides COURSE_LIB_MODE (for tests)."""
    if not callable(fn):
        raise ValueError(f"fn: got {type(fn).__name__}, expected a callable")
    mode = check_choice("mode", modes.mode() if mode is None else mode, modes.MODES)
    handle = Interactive(fn)
    if mode not in WIDGET_MODES:
        show(handle.run(**defaults(**controls)))
        return handle

    import ipywidgets
    from IPython.display import display

    knobs = {n: c.widget(n) for n, c in controls.items() if isinstance(c, CONTROLS)}
    fixed = {n: c for n, c in controls.items() if not isinstance(c, CONTROLS)}
    out = ipywidgets.Output()

    def current() -> dict:
        values = dict(fixed)
        for name, w in knobs.items():
            c = controls[name]
            values[name] = c.convert(w.value) if isinstance(c, LogSlider) else w.value
        return values

    button = ipywidgets.Button(description="Run", button_style="primary") if manual else None
    shown: dict = {}  # the settings of the output on screen

    def redraw(*_):
        values = current()
        settings = {name: values[name] for name in knobs}
        if manual and settings == shown:
            return  # a click queued behind the work that drew these very settings
        if button is not None:
            button.disabled, button.description = True, "working..."
        try:
            out.clear_output(wait=True)
            with out:
                show(handle.run(**values))
                shown.clear()
                shown.update(settings)
        finally:
            if button is not None:
                button.disabled, button.description = False, "Run"

    if manual:
        button.on_click(redraw)
        panel = ipywidgets.VBox([*knobs.values(), button])
    else:
        for w in knobs.values():
            w.observe(redraw, names="value")
        panel = ipywidgets.VBox(list(knobs.values()))
    handle.widget = ipywidgets.VBox([panel, out])
    display(handle.widget)
    redraw()
    return handle


__all__ = ["CONTROLS", "Choice", "FloatSlider", "IntSlider", "Interactive", "LogSlider",
           "Toggle", "default_of", "defaults", "interactive_plot", "show"]
