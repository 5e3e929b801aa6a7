"""Progress a student can see in a notebook: plain-text bars that stay when done.

The library draws its bars with ``tqdm.auto``, which in a notebook makes ipywidgets bars.
Those close when they finish (the output turns empty) and, once the notebook is saved and
reopened, each one's output names a widget that no longer exists. `text_progress` makes
``tqdm.auto`` draw text instead, on stdout: the outermost bar of a step stays as one
finished line (``fit: 100%|#####| 20/20 [00:04<00:00]``), bars nested inside it are not
drawn (a text stream cannot redraw two lines), and nothing is a widget. The library imports
``tqdm.auto.tqdm`` when it draws a bar, so the switch reaches every bar made afterwards.
"""

from __future__ import annotations

import sys

import tqdm.auto
import tqdm.std


class TextBar(tqdm.std.tqdm):
    """A tqdm bar on stdout that stays when done; a bar opened inside another is silent."""

    _open = 0  # bars being drawn now

    def __init__(self, *args, **kwargs):
        nested = TextBar._open > 0
        kwargs.update(file=sys.stdout, leave=not nested, ascii=kwargs.get("ascii", " #"),
                      disable=bool(kwargs.get("disable", False)) or nested)
        kwargs.setdefault("ncols", 92)
        kwargs.setdefault("mininterval", 0.5)
        super().__init__(*args, **kwargs)
        self._counted = not self.disable
        TextBar._open += self._counted

    def close(self):
        if getattr(self, "_counted", False):
            self._counted = False
            TextBar._open -= 1
        super().close()


_ORIGINAL = tqdm.auto.tqdm


def text_progress(enable: bool = True) -> None:
    """Make every ``tqdm.auto`` bar a `TextBar` (``enable=False`` restores tqdm's own)."""
    tqdm.auto.tqdm = TextBar if enable else _ORIGINAL


__all__ = ["TextBar", "text_progress"]
