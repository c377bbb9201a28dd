"""The figure: learning curves per task, interactions on a log axis, median and range.

One colour per method in every panel (qorl's paper-parameter variants share their
method's colour, dashed); the task's threshold as a black dashed line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from _peers.methods import methods_for
from _peers.report import load_runs, score
from _peers.tasks import TASKS

#: y-limits where a few very low returns would flatten every other curve (clipped).
YLIM = {"taxi": (-450.0, 30.0), "cliffwalking": (-600.0, 30.0), "cupfinder": (0.0, 520.0)}

COLOURS = {
    "q": "#9ecae1",
    "dyna": "#4292c6",
    "ps": "#08519c",
    "ps+de": "#41ab5d",
    "ps+de+tr": "#006d2c",
    "textbook-q": "#969696",
    "dqn": "#e6550d",
    "ppo": "#d62728",
}


def plot(out: Path, summary: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [t for t in TASKS if t in summary["tasks"]]
    cols = 3
    rows = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.9 * rows), squeeze=False)
    records = load_runs(out)
    current = {(r["task"], r["method"], r["seed"]) for r in summary["runs"]}
    handles: dict[str, Any] = {}
    for ax, name in zip(axes.flat, names, strict=False):
        task = TASKS[name]
        thr = summary["tasks"][name]["threshold"]
        for method in methods_for(task):
            runs = [
                r
                for r in records
                if r["task"] == name
                and r["method"] == method.name
                and (name, method.name, r["seed"]) in current
            ]
            if not runs:
                continue
            points = sorted({ev["point"] for r in runs for ev in r["evaluations"]})
            table = np.full((len(runs), len(points)), np.nan)
            index = {p: i for i, p in enumerate(points)}
            for k, r in enumerate(runs):
                for ev in r["evaluations"]:
                    table[k, index[ev["point"]]] = score(task, ev)
            keep = ~np.isnan(table).all(axis=0)
            x = np.asarray(points)[keep]
            med = np.nanmedian(table[:, keep], axis=0)
            lo = np.nanmin(table[:, keep], axis=0)
            hi = np.nanmax(table[:, keep], axis=0)
            colour = COLOURS.get(method.base, "black")
            style = "--" if method.name.startswith("paper:") else "-"
            (line,) = ax.plot(x, med, style, color=colour, lw=1.6, label=method.label)
            ax.fill_between(x, lo, hi, color=colour, alpha=0.12, lw=0)
            handles.setdefault(method.label, line)
        ax.axhline(float(thr["threshold"]), color="black", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_title(name + (" (y clipped)" if name in YLIM and name != "cupfinder" else ""))
        ax.set_xlabel("interactions")
        ax.set_ylabel(_ylabel(task.kind))
        if name in YLIM:
            ax.set_ylim(*YLIM[name])
        ax.grid(alpha=0.3, which="both", lw=0.4)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    fig.legend(
        handles.values(), handles.keys(), loc="lower center", ncol=6, fontsize=8, frameon=False
    )
    fig.suptitle(
        "qorl vs Stable-Baselines3: held-out evaluation (median and range over seeds; "
        "dotted: threshold)",
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _ylabel(kind: str) -> str:
    if kind == "toy":
        return "exact return (greedy)"
    if kind == "box":
        return "mean return (greedy)"
    return "mean actions to cup (behaviour)"
