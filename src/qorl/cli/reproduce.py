"""`qorl reproduce`: reproduce the paper's simulation experiment (Fig. 2b, 2c) on CupFinder.

Trains the five methods (Q-learning, Dyna, PS, PS+DE, PS+DE+TR) with the paper's
parameters on CupFinder, --runs runs each (10 by default), on local worker processes or
Ray; writes fig2b.png, fig2c.png, heldout.png, episodes.csv, evaluations.csv,
config.json and summary.json into --out and prints the summary table. Rerunning with the
same settings resumes: finished runs are skipped. A folder never mixes settings: other
settings than the folder's config.json are refused unless --force (which replaces its
runs). See docs/experiments.md.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from qorl.cli._common import (
    Subparsers,
    add_command,
    add_tensorboard_option,
    tensorboard_available,
)
from qorl.cli._experiment import (
    add_common_options,
    backend_options,
    base_config,
    claim_folder,
    out_folder,
    run_with_progress,
)

__all__ = ["register", "run"]


def register(sub: Subparsers) -> None:
    """Add `qorl reproduce` to ``sub``."""
    parser = add_command(sub, run)
    add_common_options(parser, runs=10, out="results")
    add_tensorboard_option(parser, ", DIR/<method>/run_<i>")


def run(args: argparse.Namespace) -> int:
    """Execute `qorl reproduce`."""
    from qorl.experiments.reproduction import finish, prepare

    config = base_config(args)
    folder = out_folder(args.out)
    options = backend_options(args, config.runs * len(config.methods))
    if args.tensorboard is not None:
        tensorboard_available()  # before anything is written
    claim_folder(config, folder, force=args.force)
    out, jobs = prepare(config, folder)
    if args.tensorboard is not None:
        jobs = [replace(job, tensorboard_dir=str(args.tensorboard)) for job in jobs]
    results, resumed = run_with_progress(
        jobs, options, not args.no_progress, lambda job: f"{job.method} run {job.run_index}"
    )
    output = finish(config, out, results, resumed=resumed)
    print(output.table)
    print(
        f"\n{len(results)} runs ({resumed} resumed from disk); results in {out}/ "
        "(fig2b.png, fig2c.png, heldout.png, summary.json, episodes.csv, config.json)"
    )
    return 0
