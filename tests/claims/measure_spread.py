"""Measure the spread across seeds behind the thresholds of test_cupfinder_claims.py.

Trains ``--groups`` disjoint groups of runs of the paper's five methods, each group
as the claims tests train it (``RUNS`` and ``group_jobs`` in ``_cupfinder_runs.py``;
group 0 is exactly what the test trains).
For every comparison of the test it prints, per group, the advantage of the better
method in standard errors (t; the test needs t > MIN_STANDARD_ERRORS) and, for
reference, the same comparison made with the training criterion of docs/experiments.md
(interactions until the mean of the last 50 episodes stays within 2 x the scripted
controller's mean on the held-out layouts; a run that never gets there counts as its
budget) instead of the number of episodes. Then each method's mean per group. Usage,
from the repository root (about 2.5 CPU-minutes per group on an idle machine)::

    nice -n 10 .venv/bin/python tests/claims/measure_spread.py --groups 4 --workers 2
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cupfinder_runs import (  # noqa: E402
    COMPARISONS,
    METHODS,
    RUNS,
    Run,
    compare,
    train_all,
)

from qorl.envs.cupfinder import ScriptedController, evaluate_policy  # noqa: E402
from qorl.experiments.analysis import training_criterion  # noqa: E402

HELDOUT_SEEDS = [2**32 + k for k in range(50)]


def criterion_t(better: list[Run], worse: list[Run], budget: int, threshold: float) -> float:
    """The comparison made with the censored training criterion (fewer is better)."""

    def reached(r: Run) -> float:
        keep = r.episode_ends <= budget
        value = training_criterion(r.episode_ends[keep], r.episode_actions[keep], threshold, 50)
        return float(budget if value is None else value)

    a = np.array([reached(r) for r in better if r.interactions >= budget])
    b = np.array([reached(r) for r in worse if r.interactions >= budget])
    se = np.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
    return float((b.mean() - a.mean()) / se) if se > 0 else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--groups", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--save", help="also pickle the runs to this file")
    args = parser.parse_args()
    start = time.perf_counter()
    threshold = 2.0 * evaluate_policy(ScriptedController(), HELDOUT_SEEDS).mean_actions
    groups = [train_all(g, args.workers) for g in range(args.groups)]
    if args.save:
        with open(args.save, "wb") as fh:
            pickle.dump(groups, fh)
    runs = "; ".join(f"{m}: " + " + ".join(f"{n} x {t}" for n, t in RUNS[m]) for m in METHODS)
    print(
        f"# {args.groups} groups of runs ({runs} per group), "
        f"{time.perf_counter() - start:.0f} s wall with {args.workers} workers; "
        f"criterion threshold {threshold:.1f} actions"
    )
    print(
        "\n| comparison | runs | t per group (group 0 = the test) | min | criterion t per group |"
    )
    print("|---|---|---|---|---|")
    for c in COMPARISONS:
        outcomes = [compare(c, runs) for runs in groups]
        ts = [o.t for o in outcomes]
        crit = (
            "; ".join(
                f"{criterion_t(runs[c.better], runs[c.worse], c.budget, threshold):.1f}"
                for runs in groups
            )
            if c.measure == "episodes"
            else "-"
        )
        cells = "; ".join(f"{t:.1f}" for t in ts)
        used = f"{c.runs_of(c.better)} vs {c.runs_of(c.worse)}"
        print(f"| {c.label} | {used} | {cells} | {min(ts):.1f} | {crit} |")
    print("\n| method | runs x interactions | episodes per group (mean +- s.e.) | value updates |")
    print("|---|---|---|---|")
    for m in METHODS:
        for count, budget in RUNS[m]:
            cells, updates = [], []
            for runs in groups:
                chosen = [r for r in runs[m] if r.interactions == budget]
                eps = np.array([r.episodes_total for r in chosen], float)
                cells.append(f"{eps.mean():.1f} +- {eps.std(ddof=1) / np.sqrt(eps.size):.1f}")
                updates.append(np.mean([r.value_updates for r in chosen]))
            print(f"| {m} | {count} x {budget} | {'; '.join(cells)} | {np.mean(updates):,.0f} |")


if __name__ == "__main__":
    main()
