"""`qorl ceiling`: policy search for the best memoryless CupFinder policy (the ceiling).

Searches the best stationary stochastic policy over CupFinder's observations (REINFORCE
on a softmax table) for a wall-time or CPU-time budget and writes ceiling.npz and
progress.csv into --out; rerunning continues from its checkpoint. --export FILE only
writes the checkpoint's best table to FILE (how the stored tables of
qorl/experiments/data/ are made). See docs/experiments.md, "The ceiling".

The search is :func:`qorl.experiments.ceiling.search`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from qorl.cli._common import CliError, Subparsers, add_command
from qorl.cli._experiment import out_folder


def register(sub: Subparsers) -> None:
    """Add `qorl ceiling` to ``sub``."""
    parser = add_command(sub, run)
    parser.add_argument("--out", required=True, help="output folder (resumes its checkpoint)")
    parser.add_argument("--minutes", type=float, default=60.0, help="wall-time budget")
    parser.add_argument("--cpu-minutes", type=float, default=None, help="CPU-time budget")
    parser.add_argument("--memory", type=int, default=0, help="the env's memory option")
    parser.add_argument("--batch", type=int, default=1000, help="episodes per gradient step")
    parser.add_argument("--learning-rate", type=float, default=0.05, help="Adam step size")
    parser.add_argument(
        "--export", default=None, help="only write the checkpoint's best table to this file"
    )
    parser.add_argument("--cpu-seconds", type=float, default=None, help="with --export: record")


def run(args: argparse.Namespace) -> int:
    """Execute `qorl ceiling`."""
    from qorl.experiments.ceiling import export, search

    out = out_folder(args.out)
    if args.export:
        if not (out / "checkpoint.npz").exists():
            raise CliError(f"--export: {str(out)!r} holds no checkpoint.npz of a search")
        export(out, Path(args.export), memory=args.memory, cpu_seconds=args.cpu_seconds)
        return 0
    if args.minutes <= 0 or args.batch <= 0 or args.memory < 0 or args.learning_rate <= 0:
        raise CliError("--minutes, --batch, --learning-rate must be positive, --memory >= 0")
    env_kwargs: dict[str, Any] = {"perception": "geometry"}
    if args.memory:
        env_kwargs["memory"] = args.memory
    meta = search(
        out,
        minutes=args.minutes,
        cpu_minutes=args.cpu_minutes,
        memory=args.memory,
        batch=args.batch,
        learning_rate=args.learning_rate,
        env_kwargs=env_kwargs,
    )
    print(json.dumps(meta, indent=2))
    return 0
