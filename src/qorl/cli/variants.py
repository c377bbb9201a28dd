"""`qorl variants`: run a suite of named variants beside the paper's methods.

Runs one suite of named variants (memory, candidates, own-tau, combined) into --out
(resumable), writes target.md beside the usual files and prints both summary tables.
See docs/experiments.md, "Memory in the state" and "Candidates".

The suites are those of :mod:`qorl.experiments.variants`, each run with
:func:`qorl.experiments.reproduction.run_experiment`.
"""

from __future__ import annotations

import argparse

from qorl.cli._common import Subparsers, add_command, require_at_least
from qorl.cli._experiment import out_folder


def register(sub: Subparsers) -> None:
    """Add `qorl variants` to ``sub``."""
    from qorl.experiments.variants import SUITES

    parser = add_command(sub, run)
    parser.add_argument("suite", choices=SUITES)
    parser.add_argument("--out", required=True, help="output folder (resumable)")
    parser.add_argument("--runs", type=int, default=10, help="runs per method")
    parser.add_argument("--interactions", type=int, default=30_000, help="interactions per run")
    parser.add_argument("--workers", type=int, default=2, help="parallel worker processes")
    parser.add_argument("--seed", type=int, default=0, help="master seed")


def run(args: argparse.Namespace) -> int:
    """Execute `qorl variants`."""
    from qorl.experiments.reproduction import run_experiment
    from qorl.experiments.variants import format_target, suite_config, target_rows

    for option, value in (
        ("--runs", args.runs),
        ("--interactions", args.interactions),
        ("--workers", args.workers),
    ):
        require_at_least(option, value, 1)
    require_at_least("--seed", args.seed, 0)
    out = out_folder(args.out)
    config = suite_config(
        args.suite, runs=args.runs, interactions=args.interactions, seed=args.seed
    )
    output = run_experiment(config, out, workers=args.workers)
    target = format_target(target_rows(config, output.results, output.summary))
    (out / "target.md").write_text(target + "\n", encoding="utf-8")
    print(output.table)
    print()
    print(target)
    return 0
