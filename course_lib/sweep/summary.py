"""A sweep's summary: per setting, the mean and standard error over seeds of each
finished trial's final evaluation (J_r, J_c, goals), env steps and wall time.

Written to ``OUT/summary.csv``, ``OUT/summary.md`` and ``OUT/summary.png`` (return and cost
against the varied field); read only from the run folders, so it is the same whenever it
is made from the same finished runs.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from course_lib.mpc.runfolder import atomic_write_text, read_progress

# column -> (summary.json key or "wall_s", heading)
METRICS = {"return": ("ep_return_mean", "return"), "cost": ("ep_cost_mean", "cost"),
           "goals": ("goals_mean", "goals"), "env_steps": ("env_steps", "env steps"),
           "wall_s": ("wall_s", "wall s")}


def trial_result(folder: Path, iterations: int) -> dict | None:
    """A finished trial's final numbers (None while it is unfinished)."""
    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if summary.get("iteration", 0) < iterations:
        return None
    rows = read_progress(folder / "progress.csv")
    values = {**summary, "wall_s": rows[-1]["wall_s"] if rows else math.nan}
    return {col: float(values[key]) for col, (key, _) in METRICS.items()}


def mean_se(values: list[float]) -> tuple[float, float]:
    """The mean and its standard error (sample std / sqrt(n); NaN for one value)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan
    mean = sum(values) / n
    if n == 1:
        return mean, math.nan
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return mean, math.sqrt(var / n)


def summarize(out) -> list[dict]:
    """One row per setting of the sweep in ``out`` (in the sweep file's order)."""
    out = Path(out)
    plan_path = out / "sweep.json"
    if not plan_path.is_file():
        raise FileNotFoundError(f"--out: {out} holds no sweep (no sweep.json)")
    plan = json.loads(plan_path.read_text())
    groups: dict[str, dict] = {}
    for t in plan["trials"]:
        group = groups.setdefault(t["key"], {"varied": t["varied"], "results": [], "n": 0})
        group["n"] += 1
        result = trial_result(out / t["name"], t["iterations"])
        if result is not None:
            group["results"].append(result)
    rows = []
    for key, group in groups.items():
        row = {"setting": key, **group["varied"], "seeds": len(group["results"]),
               "trials": group["n"]}
        for col in METRICS:
            row[f"{col}_mean"], row[f"{col}_se"] = mean_se([r[col] for r in group["results"]])
        rows.append(row)
    return rows


def _fmt(mean: float, se: float, digits: int) -> str:
    if math.isnan(mean):
        return "–"
    text = f"{mean:.{digits}f}"
    return text if math.isnan(se) else f"{text} ± {se:.{digits}f}"


def markdown(rows: list[dict], varied: list[str]) -> str:
    """The summary as a markdown table (mean ± standard error over seeds)."""
    digits = {"return": 2, "cost": 2, "goals": 2, "env_steps": 0, "wall_s": 1}
    head = ["setting", *varied, "seeds", *(h for _, h in METRICS.values())]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["setting"], *(str(r.get(v, "")) for v in varied),
                 f"{r['seeds']}/{r['trials']}",
                 *(_fmt(r[f"{c}_mean"], r[f"{c}_se"], digits[c]) for c in METRICS)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def to_csv(rows: list[dict], varied: list[str]) -> str:
    fields = ["setting", *varied, "seeds", "trials",
              *(f"{c}_{s}" for c in METRICS for s in ("mean", "se"))]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def plot(rows: list[dict], varied: list[str]):
    """Return and cost (mean ± standard error over seeds) against the varied field; a
    numeric axis when one numeric field varies, else one tick per setting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in rows if r["seeds"]]
    field = varied[0] if len(varied) == 1 else None
    numeric = field is not None and all(
        isinstance(r.get(field), (int, float)) and not isinstance(r.get(field), bool)
        for r in rows)
    xs = [r[field] for r in rows] if numeric else list(range(len(rows)))
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, (col, label) in zip(axes, (("return", "return J_r"), ("cost", "cost J_c")),
                                strict=True):
        ys = [r[f"{col}_mean"] for r in rows]
        err = [0.0 if math.isnan(r[f"{col}_se"]) else r[f"{col}_se"] for r in rows]
        ax.errorbar(xs, ys, yerr=err, marker="o", capsize=4, linestyle="-" if numeric else "")
        ax.set_ylabel(f"final {label}")
        ax.set_xlabel(field if numeric else "setting")
        if not numeric:
            ax.set_xticks(xs, [str(r.get(field)) if field else r["setting"] for r in rows],
                          rotation=30 if len(rows) > 3 else 0, ha="right" if len(rows) > 3
                          else "center", fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle("mean ± standard error over seeds")
    fig.tight_layout()
    return fig


def write(out) -> tuple[str, list[Path]]:
    """Write the summary's CSV, markdown and plot into ``out``; returns the markdown and
    the files written."""
    import matplotlib.pyplot as plt

    out = Path(out)
    rows = summarize(out)
    varied = json.loads((out / "sweep.json").read_text())["varied"]
    text = markdown(rows, varied)
    atomic_write_text(out / "summary.md", text)
    atomic_write_text(out / "summary.csv", to_csv(rows, varied))
    files = [out / "summary.md", out / "summary.csv"]
    if any(r["seeds"] for r in rows):
        fig = plot(rows, varied)
        fig.savefig(out / "summary.png", dpi=110)
        plt.close(fig)
        files.append(out / "summary.png")
    return text, files
