"""Pure analysis: run records -> learning curves, "learned" criteria, summary, table.

No I/O and no randomness here (bsuite style): functions take arrays or
:class:`~qorl.experiments.runner.RunResult` objects and return numbers.

The two "learned" criteria
--------------------------
Both compare with the scripted controller's mean actions-to-target ``S`` on the
held-out layouts (the yardstick; it sees the same kind of random layouts).

* **Training criterion** (the paper's measure, Fig. 2b, made precise): let ``A_j`` be
  the actions of training episode ``j`` (a truncated episode counts as its length,
  i.e. the cap) and ``M_j`` the trailing mean of ``A_{j-K+1..j}`` (defined for
  ``j >= K-1``). The run's *interactions to criterion* is the cumulative interaction
  count at the end of the first episode ``j*`` such that ``M_k <= F * S`` for every
  ``k >= j*`` up to the end of the run ("stays within F x the scripted controller").
  Not reached (``None``) if the last ``M`` is above ``F * S`` or the run has fewer
  than ``K`` episodes. Defaults ``K = 50``, ``F = 2``.
* **Held-out criterion** (SPEC section 5): the interaction count of the first
  evaluation whose greedy policy reaches the target on at least 90% of the held-out
  layouts with mean actions (failures counted as the cap) ``<= 2 * S``.
* **Behaviour criterion** (no 50-episode floor): the same test on the *behaviour*
  policy (the stochastic policy the agent acts with, frozen), in two readings: the
  first passing evaluation (as the held-out criterion), and the first evaluation from
  which every later one passes (lasting, as the training criterion "stays"). Its only
  floor is the evaluation interval (1000 interactions).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from qorl._types import FloatArray
from qorl.experiments.config import ExperimentConfig
from qorl.experiments.runner import RunResult


def moving_average(values: Sequence[float] | FloatArray, window: int) -> FloatArray:
    """Trailing mean over the last ``window`` values; NaN where fewer are available.

    ``out[j] = mean(values[j-window+1 .. j])`` for ``j >= window-1``.
    """
    if window <= 0:
        raise ValueError(f"window must be positive, got {window!r}")
    x = np.asarray(values, dtype=np.float64)
    out = np.full(x.shape, np.nan)
    if x.size >= window:
        csum = np.concatenate(([0.0], np.cumsum(x)))
        out[window - 1 :] = (csum[window:] - csum[:-window]) / window
    return out


def training_criterion(
    interactions: Sequence[int] | np.ndarray,
    actions: Sequence[float] | np.ndarray,
    threshold: float,
    window: int,
) -> int | None:
    """Interactions at the end of the first episode after which the trailing
    ``window``-episode mean of ``actions`` stays ``<= threshold``; None if never."""
    inter = np.asarray(interactions, dtype=np.int64)
    if inter.shape != np.shape(actions):
        raise ValueError("interactions and actions must have the same length")
    ma = moving_average(actions, window)
    if ma.size < window or not ma[-1] <= threshold:
        return None
    above = np.nonzero(~(ma <= threshold))[0]  # NaN counts as "not within"
    first = int(above[-1]) + 1 if above.size else 0
    return int(inter[first])


def heldout_criterion(
    interactions: Sequence[int] | np.ndarray,
    mean_actions: Sequence[float] | np.ndarray,
    success_rate: Sequence[float] | np.ndarray,
    threshold: float,
    min_success: float,
    *,
    lasting: bool = False,
) -> int | None:
    """Interactions of the first evaluation with ``success_rate >= min_success`` and
    ``mean_actions <= threshold``; with ``lasting``, of the first evaluation from which
    *every* later evaluation passes (None if the last one fails). None if none."""
    inter = np.asarray(interactions, dtype=np.int64)
    mean = np.asarray(mean_actions, dtype=np.float64)
    success = np.asarray(success_rate, dtype=np.float64)
    if not (inter.shape == mean.shape == success.shape):
        raise ValueError("interactions, mean_actions and success_rate must have the same length")
    ok = (success >= min_success) & (mean <= threshold)
    if lasting:
        if not ok.size or not ok[-1]:
            return None
        failing = np.nonzero(~ok)[0]
        return int(inter[failing[-1] + 1 if failing.size else 0])
    first = np.nonzero(ok)[0]
    return int(inter[first[0]]) if first.size else None


def episode_curve(
    interactions: Sequence[int] | np.ndarray,
    actions: Sequence[float] | np.ndarray,
    edges: Sequence[float] | np.ndarray,
) -> FloatArray:
    """Actions-to-target of one run binned by interaction count (Fig. 2b).

    Bin ``b`` covers interactions ``(edges[b], edges[b+1]]``. Its value is the mean of
    ``actions`` over the episodes that *end* in the bin; if none ends there, the
    actions of the first episode ending after the bin (the episode in progress
    during the whole bin); NaN after the last finished episode.
    """
    inter = np.asarray(interactions, dtype=np.float64)
    acts = np.asarray(actions, dtype=np.float64)
    e = np.asarray(edges, dtype=np.float64)
    if inter.shape != acts.shape:
        raise ValueError("interactions and actions must have the same length")
    if e.ndim != 1 or e.size < 2 or np.any(np.diff(e) <= 0):
        raise ValueError("edges must be an increasing sequence of at least two values")
    out = np.full(e.size - 1, np.nan)
    for b in range(e.size - 1):
        inside = (inter > e[b]) & (inter <= e[b + 1])
        if inside.any():
            out[b] = acts[inside].mean()
        else:
            later = np.nonzero(inter > e[b + 1])[0]
            if later.size:
                out[b] = acts[later[0]]
    return out


def cumulative_at(
    interactions: Sequence[int] | np.ndarray,
    cumulative: Sequence[float] | np.ndarray,
    points: Sequence[float] | np.ndarray,
) -> FloatArray:
    """A cumulative count (e.g. value updates) known at some interaction counts,
    linearly interpolated at ``points`` with (0, 0) prepended (Fig. 2c)."""
    x = np.concatenate(([0.0], np.asarray(interactions, dtype=np.float64)))
    y = np.concatenate(([0.0], np.asarray(cumulative, dtype=np.float64)))
    if x.shape != y.shape:
        raise ValueError("interactions and cumulative must have the same length")
    return np.interp(np.asarray(points, dtype=np.float64), x, y)


def curve_edges(total_interactions: int, bins: int = 40) -> FloatArray:
    """``bins + 1`` equally spaced bin edges from 0 to ``total_interactions``."""
    if total_interactions <= 0 or bins <= 0:
        raise ValueError("total_interactions and bins must be positive")
    return np.linspace(0.0, float(total_interactions), bins + 1)


def across_runs(
    curves: Sequence[Sequence[float] | FloatArray] | np.ndarray,
) -> tuple[FloatArray, FloatArray]:
    """(mean, standard error of the mean) across runs, ignoring NaN entries."""
    stack = np.asarray(curves, dtype=np.float64)
    if stack.ndim != 2:
        raise ValueError("curves must be a (runs, points) array")
    count = np.sum(~np.isnan(stack), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        total = np.nansum(stack, axis=0)
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        sq = np.nansum((stack - mean) ** 2, axis=0)
        std = np.where(count > 1, np.sqrt(sq / np.maximum(count - 1, 1)), 0.0)
        sem = np.where(count > 0, std / np.sqrt(np.maximum(count, 1)), np.nan)
    return mean, sem


# --------------------------------------------------------------- per-run stats
def run_training_criterion(
    result: RunResult, reference: float, config: ExperimentConfig
) -> int | None:
    """:func:`training_criterion` of one run (threshold ``criterion_factor * reference``)."""
    return training_criterion(
        [e.interactions for e in result.episodes],
        [e.actions for e in result.episodes],
        config.criterion_factor * reference,
        config.criterion_window,
    )


def run_heldout_criterion(
    result: RunResult,
    reference: float,
    config: ExperimentConfig,
    *,
    behaviour: bool = False,
    lasting: bool = False,
) -> int | None:
    """:func:`heldout_criterion` of one run (threshold ``heldout_factor * reference``)
    on the greedy policy's evaluations, or (``behaviour``) on the behaviour policy's:
    the first passing one, or (``lasting``) the first from which all later ones pass."""
    evaluations = result.evaluations
    return heldout_criterion(
        [v.interactions for v in evaluations],
        [v.behaviour_mean_actions if behaviour else v.mean_actions for v in evaluations],
        [v.behaviour_success_rate if behaviour else v.success_rate for v in evaluations],
        config.heldout_factor * reference,
        config.heldout_success,
        lasting=lasting,
    )


def _stat(values: Sequence[float | int | None]) -> dict[str, Any]:
    present = [float(v) for v in values if v is not None]
    return {
        "mean": float(np.mean(present)) if present else None,
        "per_run": list(values),
    }


def _criterion_stat(values: Sequence[int | None], budget: int) -> dict[str, Any]:
    stat = _stat(values)
    stat["reached"] = sum(v is not None for v in values)
    # Unreached runs counted as the whole budget: a lower bound on the true mean.
    stat["mean_censored"] = float(np.mean([budget if v is None else v for v in values]))
    return stat


def summarize(
    config: ExperimentConfig,
    results: Sequence[RunResult],
    reference: Mapping[str, Any],
) -> dict[str, Any]:
    """``summary.json``: per method the interactions to criterion (mean, per run),
    total value updates, final actions-to-target, wall seconds, and more."""
    scripted = float(reference["mean_actions"])
    by_method: dict[str, list[RunResult]] = {m.name: [] for m in config.methods}
    for r in results:
        by_method.setdefault(r.method, []).append(r)
    methods: dict[str, Any] = {}
    for spec in config.methods:
        runs = sorted(by_method[spec.name], key=lambda r: r.run_index)
        final = [r.final_evaluation for r in runs]
        last_window = [
            float(np.mean([e.actions for e in r.episodes[-config.criterion_window :]]))
            if r.episodes
            else None
            for r in runs
        ]
        methods[spec.name] = {
            "label": spec.label,
            "runs": len(runs),
            "run_indices": [r.run_index for r in runs],
            "interactions_to_criterion": _criterion_stat(
                [run_training_criterion(r, scripted, config) for r in runs], config.interactions
            ),
            "heldout_interactions_to_criterion": _criterion_stat(
                [run_heldout_criterion(r, scripted, config) for r in runs], config.interactions
            ),
            "total_value_updates": _stat([r.total_value_updates for r in runs]),
            "final_actions_to_target": _stat([f.mean_actions if f else None for f in final]),
            "final_success_rate": _stat([f.success_rate if f else None for f in final]),
            "final_training_actions": _stat(last_window),
            "episodes": _stat([len(r.episodes) for r in runs]),
            "wall_seconds": _stat([r.wall_seconds for r in runs]),
            "eval_seconds": _stat([r.eval_seconds for r in runs]),
            "behaviour_final_actions_to_target": _stat(
                [f.behaviour_mean_actions if f else None for f in final]
            ),
            "behaviour_final_success_rate": _stat(
                [f.behaviour_success_rate if f else None for f in final]
            ),
            "behaviour_heldout_interactions_to_criterion": _criterion_stat(
                [run_heldout_criterion(r, scripted, config, behaviour=True) for r in runs],
                config.interactions,
            ),
            "behaviour_heldout_interactions_to_lasting_criterion": _criterion_stat(
                [
                    run_heldout_criterion(r, scripted, config, behaviour=True, lasting=True)
                    for r in runs
                ],
                config.interactions,
            ),
        }
    return {
        "interactions": config.interactions,
        "runs": config.runs,
        "tau": config.tau,
        "scripted_controller": {
            "mean_actions": scripted,
            "success_rate": float(reference.get("success_rate", math.nan)),
            "layouts": config.eval_layouts,
        },
        "criterion": {
            "training": (
                f"first interaction count after which the mean actions-to-target of the last "
                f"{config.criterion_window} training episodes stays <= "
                f"{config.criterion_factor:g} x the scripted controller's mean ({scripted:.1f})"
            ),
            "training_threshold": config.criterion_factor * scripted,
            "heldout": (
                f"first evaluation (every {config.eval_every} interactions, "
                f"{config.eval_layouts} held-out layouts) with success >= "
                f"{config.heldout_success:.0%} and mean actions <= {config.heldout_factor:g} x "
                f"the scripted controller's mean"
            ),
            "heldout_threshold": config.heldout_factor * scripted,
            "behaviour_heldout": (
                "the held-out test on the behaviour policy (the agent's stochastic action "
                "selection, frozen): first passing evaluation, and first evaluation from "
                "which every later one passes (lasting)"
            ),
        },
        "methods": methods,
    }


def _fmt(value: Any, digits: int = 0) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float) and digits:
        return f"{value:.{digits}f}"
    return f"{value:,.0f}"


def format_table(summary: Mapping[str, Any]) -> str:
    """The summary as a fixed-width text table (also valid Markdown): per method the
    training and held-out criteria, then the final greedy and behaviour policies on the
    held-out layouts; then the ceiling (if known) and the scripted controller."""
    header = (
        "| method | to criterion (train) | reached | held-out greedy | reached "
        "| held-out behaviour, lasting | reached | value updates | greedy actions "
        "| greedy success | behaviour actions | behaviour success | wall s/run |"
    )
    lines = [header, "|" + "---|" * 13]
    for name, m in summary["methods"].items():
        tc, hc = m["interactions_to_criterion"], m["heldout_interactions_to_criterion"]
        bc = m.get("behaviour_heldout_interactions_to_lasting_criterion")
        runs = m["runs"]
        lines.append(
            "| "
            + " | ".join(
                [
                    name,
                    _fmt(tc["mean"]),
                    f"{tc['reached']}/{runs}",
                    _fmt(hc["mean"]),
                    f"{hc['reached']}/{runs}",
                    _fmt(bc["mean"]) if bc else "-",
                    f"{bc['reached']}/{runs}" if bc else "-",
                    _fmt(m["total_value_updates"]["mean"]),
                    _fmt(m["final_actions_to_target"]["mean"], 1),
                    _fmt(m["final_success_rate"]["mean"], 2),
                    _fmt(m.get("behaviour_final_actions_to_target", {}).get("mean"), 1),
                    _fmt(m.get("behaviour_final_success_rate", {}).get("mean"), 2),
                    _fmt(m["wall_seconds"]["mean"], 2),
                ]
            )
            + " |"
        )
    sc = summary["scripted_controller"]
    ceiling = summary.get("ceiling")
    if ceiling:
        lines.append(
            f"| ceiling ({ceiling['label']}) | | | | | | | | "
            f"{_fmt(ceiling['greedy']['mean_actions'], 1)} | "
            f"{_fmt(ceiling['greedy']['success_rate'], 2)} | "
            f"{_fmt(ceiling['behaviour']['mean_actions'], 1)} | "
            f"{_fmt(ceiling['behaviour']['success_rate'], 2)} | |"
        )
    lines.append(
        f"| scripted controller (has memory) | | | | | | | | | | "
        f"{_fmt(float(sc['mean_actions']), 1)} | {_fmt(float(sc['success_rate']), 2)} | |"
    )
    lines.append("")
    lines.append(
        f"scripted controller on the {sc['layouts']} held-out layouts: mean "
        f"{sc['mean_actions']:.1f} actions, success {sc['success_rate']:.0%}; "
        f"'to criterion' = mean over the runs that reached it"
    )
    return "\n".join(lines)


def criterion_grid(
    config: ExperimentConfig,
    results: Sequence[RunResult],
    reference: Mapping[str, Any],
    windows: Sequence[int] = (20, 50, 100),
    factors: Sequence[float] = (1.5, 2.0, 3.0),
) -> list[dict[str, Any]]:
    """Sensitivity of the training criterion to its K (window) and F (factor): one
    row per (K, F) with, per method, ``reached`` and ``mean_censored``."""
    rows = []
    for window in windows:
        for factor in factors:
            cfg = config.replace(criterion_window=int(window), criterion_factor=float(factor))
            summary = summarize(cfg, results, reference)
            rows.append(
                {
                    "window": int(window),
                    "factor": float(factor),
                    "methods": {
                        name: {
                            "reached": m["interactions_to_criterion"]["reached"],
                            "runs": m["runs"],
                            "mean_censored": m["interactions_to_criterion"]["mean_censored"],
                        }
                        for name, m in summary["methods"].items()
                    },
                }
            )
    return rows


def format_criterion_grid(rows: Sequence[Mapping[str, Any]]) -> str:
    """:func:`criterion_grid` as a Markdown table (cells: censored mean, reached/runs)."""
    if not rows:
        return "(no rows)"
    names = list(rows[0]["methods"])
    lines = ["| K | F | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 2)]
    for row in rows:
        cells = [
            f"{m['mean_censored']:,.0f} ({m['reached']}/{m['runs']})"
            for m in (row["methods"][n] for n in names)
        ]
        lines.append(f"| {row['window']} | {row['factor']:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
