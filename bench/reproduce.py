"""Time the full default reproduction (5 methods x 10 runs) and compare with a baseline.

Usage::

    .venv/bin/python bench/reproduce.py [--runs 10] [--workers 2] [--baseline-runs 2] [--tau T]

Times, in this one process:

1. the full default reproduction (``qorl reproduce`` defaults: the 5 paper methods,
   ``--runs`` runs, default interactions and evaluation) with ``--workers`` local
   worker processes, into a fresh temporary folder (no resume);
2. the baseline: the same experiment with ``--baseline-runs`` runs per method on one
   worker (in-process).

It prints both wall times, the time per run of each, the parallel speedup
(baseline seconds per run / parallel seconds per run), and how the time splits into
training and held-out evaluation. Benchmarks are not tests: nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from qorl.experiments.config import ExperimentConfig
from qorl.experiments.reproduction import run_experiment


def _time(config: ExperimentConfig, workers: int, out: Path) -> tuple[float, float, float]:
    start = time.perf_counter()
    output = run_experiment(config, out, workers=workers)
    wall = time.perf_counter() - start
    train = sum(r.wall_seconds for r in output.results)
    evals = sum(r.eval_seconds for r in output.results)
    return wall, train, evals


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--baseline-runs", type=int, default=2)
    parser.add_argument("--interactions", type=int, default=None)
    parser.add_argument("--tau", type=float, default=None)
    args = parser.parse_args()

    base = ExperimentConfig()
    if args.interactions is not None:
        base = base.replace(interactions=args.interactions)
    if args.tau is not None:
        base = base.replace(tau=args.tau)
    full = base.replace(runs=args.runs)
    baseline = base.replace(runs=args.baseline_runs)
    n_full = full.runs * len(full.methods)
    n_base = baseline.runs * len(baseline.methods)
    print(
        f"machine: {platform.node()} {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}"
    )
    print(
        f"config: {len(full.methods)} methods, {full.interactions} interactions/run, "
        f"eval every {full.eval_every} on {full.eval_layouts} layouts, tau {full.tau}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        # warm-up: compile/load numba caches so neither measurement pays for it
        run_experiment(
            base.replace(runs=1, interactions=200, eval_every=0, eval_layouts=2),
            Path(tmp) / "warmup",
            workers=1,
            figures=False,
        )
        wall_full, train_full, eval_full = _time(full, args.workers, Path(tmp) / "full")
        wall_base, train_base, eval_base = _time(baseline, 1, Path(tmp) / "baseline")
    per_full = wall_full / n_full
    per_base = wall_base / n_base
    print(
        f"full reproduction: {n_full} runs, {args.workers} workers: {wall_full:.1f} s "
        f"({per_full:.2f} s/run); in runs: training {train_full:.1f} s, "
        f"held-out evaluation {eval_full:.1f} s"
    )
    print(
        f"baseline: {n_base} runs, 1 worker: {wall_base:.1f} s ({per_base:.2f} s/run); "
        f"training {train_base:.1f} s, evaluation {eval_base:.1f} s"
    )
    print(f"speedup per run ({args.workers} workers vs 1): {per_base / per_full:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
