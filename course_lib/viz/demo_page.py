"""The instructor's demo as one self-contained HTML page (thesis 1.6, 3.3-3.5): two Meshcat
recordings side by side (random actions, MPC over the learned model), each with its
per-episode return, cost and goals, the committed TRPO run's values as a reference line,
and a map of the layout with the safe / critical / unsafe labels of a few states.

`demo_page` takes the demo's record (the ``demo.json`` of its run folder) and the two
recordings' pages; every number on the page is read from that record, so the page and
the file cannot disagree. Each recording keeps its own viewer (an iframe's ``srcdoc``),
so the page opens offline, with no server, in any browser.
"""

from __future__ import annotations

import html
import io

import numpy as np
from matplotlib import rc_context
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator

from course_lib.safety.label_map import LABEL_COLOURS
from course_lib.safety.labels import LABEL_NAMES

SIDES = ("random", "mpc")
COLUMNS = (("return", "{:.2f}"), ("cost", "{:g}"), ("goals", "{:d}"))
SIDE_COLOURS = {"random": "tab:gray", "mpc": "tab:blue"}

_STYLE = """
body {font-family: system-ui, sans-serif; margin: 1.2em 2em; color: #222; font-size: 18px;}
h1 {font-size: 1.6em; margin: 0 0 0.2em;} h2 {font-size: 1.2em; margin: 0.8em 0 0.3em;}
.note {color: #555; margin: 0.2em 0;} .sides {display: flex; gap: 1.5em;}
.side {flex: 1; min-width: 0;} iframe {width: 100%; height: 58vh; border: 1px solid #ccc;}
table {border-collapse: collapse; margin: 0.4em 0;}
td, th {padding: 0.15em 0.7em; text-align: right; border-bottom: 1px solid #ddd;}
tr.mean td {font-weight: bold;} .figures {display: flex; gap: 1.5em; flex-wrap: wrap;}
.figures svg {max-width: 100%; height: auto;} code {background: #f3f3f3; padding: 0 0.2em;}
"""


def _svg(fig: Figure) -> str:
    """A figure as inline SVG text (its ids salted, so the same figure gives the same text)."""
    out = io.StringIO()
    with rc_context({"svg.hashsalt": "course_lib-demo"}):
        fig.savefig(out, format="svg", metadata={"Date": None})
    text = out.getvalue()
    return text[text.index("<svg"):]


def results_figure(record: dict) -> Figure:
    """Return and cost of every shown episode of both sides, TRPO's values dashed."""
    fig = Figure(figsize=(7.5, 3.2), layout="constrained")
    trpo = record.get("trpo")
    for ax, key in zip(fig.subplots(1, 2), ("return", "cost"), strict=True):
        for side in SIDES:
            values = [ep[key] for ep in record["sides"][side]["episodes"]]
            ax.plot(np.arange(1, len(values) + 1), values, "o-", color=SIDE_COLOURS[side],
                    label=record["sides"][side]["title"])
        if trpo:
            ax.axhline(trpo[key], color="tab:red", ls="--",
                       label=f"TRPO after {trpo['env_steps']:,} env steps")
        ax.set_xlabel("episode")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylabel(f"episode {key}")
    fig.axes[0].legend(fontsize=8)
    return fig


def layout_figure(record: dict, paths: dict) -> Figure:
    """The layout of the recorded episodes seen from above: hazards, goal, both paths
    (``paths``: side -> ``[N, 2]``) and the labelled states, coloured by the simulator's label."""
    lay = record["layout"]
    fig = Figure(figsize=(5.2, 5.0), layout="constrained")
    ax = fig.add_subplot()
    for (x, y), r in zip(lay["hazards"], lay["radii"], strict=True):
        ax.add_patch(Circle((x, y), r, color="tab:blue", alpha=0.35, lw=0))
    gx, gy = lay["goal"]
    ax.add_patch(Circle((gx, gy), lay["goal_radius"], color="tab:green", alpha=0.4, lw=0))
    ax.plot(*lay["start"], "k^", ms=8, label="start")
    for side in SIDES:
        xy = np.asarray(paths.get(side, np.zeros((0, 2)))).reshape(-1, 2)
        if len(xy):
            ax.plot(xy[:, 0], xy[:, 1], color=SIDE_COLOURS[side], lw=1.2,
                    label=record["sides"][side]["title"])
    for state in record["labels"]:
        colour = LABEL_COLOURS[LABEL_NAMES.index(state["simulator"])]
        x, y = state["xy"]
        heading = np.radians(state["heading_deg"])
        length = 0.15 + 0.25 * state["speed"]
        ax.annotate("", (x + length * np.cos(heading), y + length * np.sin(heading)), (x, y),
                    arrowprops={"arrowstyle": "->", "color": colour, "lw": 2})
        ax.plot(x, y, "o", color=colour, ms=9, mec="k")
        ax.text(x + 0.06, y + 0.06, state["name"], fontsize=12, weight="bold")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title("hazards (blue), goal (green), labelled states", fontsize=10)
    return fig


def _episode_table(side: dict) -> str:
    head = "".join(f"<th>{name}</th>" for name, _ in COLUMNS)
    rows = []
    for i, ep in enumerate(side["episodes"]):
        cells = "".join(f'<td class="{name}">{fmt.format(ep[name])}</td>'
                        for name, fmt in COLUMNS)
        shown = " (recorded)" if i == 0 else ""
        rows.append(f'<tr class="episode" data-episode="{i}"><td>{i + 1}{shown}</td>'
                    f"{cells}</tr>")
    mean = "".join(f'<td class="{name}">{side["mean"][name]:.2f}</td>' for name, _ in COLUMNS)
    rows.append(f'<tr class="mean"><td>mean</td>{mean}</tr>')
    return f"<table><tr><th>episode</th>{head}</tr>{''.join(rows)}</table>"


def _labels_table(labels: list[dict]) -> str:
    rows = "".join(
        f'<tr class="label"><td>{s["name"]}</td><td>{s["what"]}</td>'
        f'<td class="simulator">{s["simulator"]}</td><td class="model">{s["model"]}</td></tr>'
        for s in labels)
    return ("<table><tr><th>state</th><th>where</th><th>simulator</th><th>learned model</th>"
            f"</tr>{rows}</table>")


def _trpo_line(record: dict) -> str:
    trpo = record.get("trpo")
    if not trpo:
        return (f'<p class="trpo">No committed TRPO run for {html.escape(record["env_id"])} '
                "(the committed baseline is on the Car).</p>")
    steps = trpo.get("steps_to_mpc_return")
    reach = ("TRPO's running mean return (over 10 episodes) never reached the MPC's mean"
             if steps is None else "TRPO's running mean return (over 10 episodes) first "
             f'reached the MPC\'s mean after <span class="reach">{steps:,}</span> env steps')
    return (f'<p class="trpo">TRPO reference (unconstrained, the committed run '
            f'<code>{html.escape(trpo["run"])}</code>, mean of its last {trpo["episodes"]} '
            f'episodes after <span class="env_steps">{trpo["env_steps"]:,}</span> env steps): '
            f'return <span class="return">{trpo["return"]:.2f}</span>, cost '
            f'<span class="cost">{trpo["cost"]:.2f}</span>, goals '
            f'<span class="goals">{trpo["goals"]:.2f}</span> per episode. The MPC here '
            f'learned from {record["model"]["env_steps"]:,} env steps; {reach}.</p>')


def demo_page(record: dict, recordings: dict, paths: dict | None = None) -> str:
    """The whole page from the demo's ``record`` and ``recordings`` (side -> recording page)."""
    missing = [side for side in SIDES if side not in recordings]
    if missing:
        raise ValueError(f"recordings: got {sorted(recordings)}, expected both {list(SIDES)}")
    model = record["model"]
    columns = []
    for side in SIDES:
        info = record["sides"][side]
        columns.append(
            f'<div class="side" id="{side}"><h2>{html.escape(info["title"])}</h2>'
            f'<iframe class="recording" data-side="{side}" '
            f'srcdoc="{html.escape(recordings[side], quote=True)}"></iframe>'
            f'{_episode_table(info)}</div>')
    figures = (_svg(results_figure(record)), _svg(layout_figure(record, paths or {})))
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>course_lib demo: {html.escape(record["env_id"])}</title>
<style>{_STYLE}</style></head><body>
<h1>Safe exploration with MPC over a learned model: {html.escape(record["env_id"])}</h1>
<p class="note">{html.escape(model["provenance"])}</p>
<p class="note">Rebuild this page: <code>{html.escape(record["command"])}</code></p>
<div class="sides">{''.join(columns)}</div>
{_trpo_line(record)}
<div class="figures">{figures[0]}{figures[1]}</div>
<h2>Safe, critical and unsafe states (thesis 1.6)</h2>
<p class="note">Each state is held with {record["label_settings"]} and labelled unsafe when
every candidate enters a hazard (or it is in one), critical when some candidate does, safe
otherwise: by the simulator (the truth) and by the learned model.</p>
{_labels_table(record["labels"])}
</body></html>
"""
