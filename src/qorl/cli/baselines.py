"""`qorl baselines`: mean actions-to-target of the scripted and random controllers.

Runs the scripted reference controller and a random policy on CupFinder layouts and
reports mean/median actions-to-target and success rate. Episode i runs on the layout of
seed --seed + i; a truncated episode counts as --max-steps actions (SPEC Sec. 5).

Usage::

    qorl baselines [--episodes 100] [--seed 0] [--perception geometry|camera] [--max-steps 500]
"""

from __future__ import annotations

import argparse

from qorl.cli._common import Subparsers, add_command, require_at_least
from qorl.envs import CUPFINDER_MAX_EPISODE_STEPS


def register(sub: Subparsers) -> None:
    """Add the ``baselines`` parser to ``sub``."""
    parser = add_command(sub, run)
    parser.add_argument(
        "--episodes",
        type=int,
        default=100,
        help="layouts (episodes) per controller (default %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="first layout seed; episode i uses seed+i (default %(default)s)",
    )
    parser.add_argument(
        "--perception",
        choices=("geometry", "camera"),
        default="geometry",
        help="how the cup is seen: ray-cast geometry, or the camera frame through the "
        "vision pipeline (default %(default)s)",
    )
    parser.add_argument(
        "--max-steps",
        type=int,
        default=CUPFINDER_MAX_EPISODE_STEPS,
        help="episode cap, counted as a failure (default %(default)s)",
    )


def run(args: argparse.Namespace) -> int:
    from qorl.envs.cupfinder import RandomController, ScriptedController, evaluate_policy

    require_at_least("--episodes", args.episodes, 1)
    require_at_least("--seed", args.seed, 0)
    require_at_least("--max-steps", args.max_steps, 1)
    seeds = range(args.seed, args.seed + args.episodes)
    print(
        f"CupFinder baselines: {args.episodes} layouts (seeds "
        f"{args.seed}..{args.seed + args.episodes - 1}), "
        f"perception={args.perception}, cap {args.max_steps} actions"
    )
    print(f"{'controller':<12} {'mean':>8} {'median':>8} {'success':>8}")
    controllers = (("scripted", ScriptedController()), ("random", RandomController(args.seed)))
    for name, controller in controllers:
        result = evaluate_policy(
            controller, seeds, max_steps=args.max_steps, perception=args.perception
        )
        print(
            f"{name:<12} {result.mean_actions:8.1f} {result.median_actions:8.1f} "
            f"{100 * result.success_rate:7.0f}%"
        )
    return 0
