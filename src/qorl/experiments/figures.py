"""The paper's Fig. 2b and 2c (and a held-out evaluation figure) from run records.

Matplotlib is imported lazily with the non-interactive ``Agg`` backend; the curves
come from the pure functions of :mod:`qorl.experiments.analysis`.

* ``fig2b.png``: mean actions-to-target of training episodes vs. real interactions,
  binned (:func:`~qorl.experiments.analysis.episode_curve`), mean across runs with a
  band of +- one standard error; the scripted controller's mean as a dashed line.
* ``fig2c.png``: cumulative value updates vs. real interactions (log y), mean across
  runs with a band spanning the runs' minimum and maximum.
* ``heldout.png``: the greedy and the behaviour policy on the held-out layouts (mean
  actions, failures counted as the cap) at each evaluation, mean +- standard error
  across runs, with the scripted controller and the ceiling.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qorl.experiments.analysis import across_runs, cumulative_at, curve_edges, episode_curve
from qorl.experiments.config import ExperimentConfig
from qorl.experiments.runner import RunResult

_COLORS: dict[str, str] = {
    "q": "tab:gray",
    "dyna": "tab:blue",
    "ps": "tab:green",
    "ps+de": "tab:orange",
    "ps+de+tr": "tab:red",
}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _group(config: ExperimentConfig, results: Sequence[RunResult]) -> dict[str, list[RunResult]]:
    groups: dict[str, list[RunResult]] = {m.name: [] for m in config.methods}
    for r in results:
        groups.setdefault(r.method, []).append(r)
    return groups


def plot_fig2b(
    config: ExperimentConfig,
    results: Sequence[RunResult],
    reference: Mapping[str, Any],
    path: str | Path,
    bins: int = 30,
) -> None:
    """Fig. 2b: mean actions-to-target vs. interactions, band across runs."""
    plt = _pyplot()
    edges = curve_edges(config.interactions, bins)
    centers = 0.5 * (edges[:-1] + edges[1:])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for spec in config.methods:
        runs = _group(config, results)[spec.name]
        if not runs:
            continue
        curves = [
            episode_curve(
                [e.interactions for e in r.episodes], [e.actions for e in r.episodes], edges
            )
            for r in runs
        ]
        mean, sem = across_runs(curves)
        color = _COLORS.get(spec.name)
        ax.plot(centers, mean, label=f"{spec.label} ({len(runs)} runs)", color=color)
        ax.fill_between(centers, mean - sem, mean + sem, color=color, alpha=0.2, linewidth=0)
    ax.axhline(
        float(reference["mean_actions"]),
        color="black",
        linestyle="--",
        linewidth=1,
        label="scripted controller",
    )
    ax.set_xlabel("real interactions (s, a, r, s' iterations)")
    ax.set_ylabel("actions to reach the target (training episodes)")
    ax.set_title("CupFinder: actions to target (mean +- s.e. across runs)")
    ax.set_xlim(0, config.interactions)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_fig2c(
    config: ExperimentConfig, results: Sequence[RunResult], path: str | Path, points: int = 100
) -> None:
    """Fig. 2c: cumulative value updates vs. interactions (log scale)."""
    plt = _pyplot()
    grid = np.linspace(0.0, float(config.interactions), points + 1)[1:]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for spec in config.methods:
        runs = _group(config, results)[spec.name]
        if not runs:
            continue
        curves = np.array(
            [
                cumulative_at(
                    [*(e.interactions for e in r.episodes), r.interactions],
                    [*(e.value_updates for e in r.episodes), r.total_value_updates],
                    grid,
                )
                for r in runs
            ]
        )
        color = _COLORS.get(spec.name)
        mean = curves.mean(axis=0)
        ax.plot(grid, np.maximum(mean, 1.0), label=spec.label, color=color)
        ax.fill_between(
            grid,
            np.maximum(curves.min(axis=0), 1.0),
            np.maximum(curves.max(axis=0), 1.0),
            color=color,
            alpha=0.2,
            linewidth=0,
        )
    ax.set_yscale("log")
    ax.set_xlabel("real interactions (s, a, r, s' iterations)")
    ax.set_ylabel("cumulative value updates")
    ax.set_title("CupFinder: cumulative value updates (mean, band = min..max)")
    ax.set_xlim(0, config.interactions)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_heldout(
    config: ExperimentConfig,
    results: Sequence[RunResult],
    reference: Mapping[str, Any],
    path: str | Path,
    ceiling: Mapping[str, Any] | None = None,
) -> None:
    """Held-out evaluation vs. interactions, two panels: the greedy policy (left) and the
    behaviour policy (right, the stochastic policy the agent acts with, frozen); mean
    actions on the fixed layouts (failures = cap), mean +- s.e. across runs; the
    scripted controller, the criterion and (if known) the ceiling as lines."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    scripted = float(reference["mean_actions"])
    for ax, attr, title in (
        (axes[0], "mean_actions", "greedy policy (argmax Q)"),
        (axes[1], "behaviour_mean_actions", "behaviour policy (as it acts, frozen)"),
    ):
        for spec in config.methods:
            runs = _group(config, results)[spec.name]
            if not runs:
                continue
            points = sorted({v.interactions for r in runs for v in r.evaluations})
            table = np.full((len(runs), len(points)), np.nan)
            for i, r in enumerate(runs):
                for v in r.evaluations:
                    table[i, points.index(v.interactions)] = getattr(v, attr)
            mean, sem = across_runs(table)
            color = _COLORS.get(spec.name)
            ax.plot(points, mean, marker="o", markersize=3, label=spec.label, color=color)
            ax.fill_between(points, mean - sem, mean + sem, color=color, alpha=0.2, linewidth=0)
        ax.axhline(
            scripted, color="black", linestyle="--", linewidth=1, label="scripted controller"
        )
        ax.axhline(
            config.heldout_factor * scripted,
            color="black",
            linestyle=":",
            linewidth=1,
            label=f"criterion ({config.heldout_factor:g} x scripted)",
        )
        if ceiling:
            key = "greedy" if attr == "mean_actions" else "behaviour"
            ax.axhline(
                float(ceiling[key]["mean_actions"]),
                color="tab:purple",
                linestyle="-.",
                linewidth=1,
                label=f"ceiling ({ceiling['label']}, {key})",
            )
        ax.set_xlabel("real interactions")
        ax.set_title(title, fontsize=10)
        ax.set_xlim(0, config.interactions)
        ax.set_ylim(0, config.eval_max_steps * 1.02)
    axes[0].set_ylabel(f"actions to target ({config.eval_layouts} held-out layouts)")
    axes[1].legend(fontsize=7)
    fig.suptitle("CupFinder: held-out evaluation (failures = cap)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
