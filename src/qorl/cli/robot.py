"""`qorl robot serve-sim`: serve the CupFinder simulator as a robot over the wire protocol.

    qorl robot serve-sim --bind tcp://127.0.0.1:5555 --action-time 0.4 --time-scale 1 --seed 0

Each action takes ``--action-time / --time-scale`` seconds of wall time; the robot
acts only on command (see ``docs/protocol.md``). Stop it with Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import Any

from qorl.cli import CliError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``qorl robot`` (with its ``serve-sim`` sub-command) to ``sub``."""
    parser = sub.add_parser(
        "robot",
        help="robots for real-time learning (serve-sim)",
        description="Robots for quasi-online real-time learning.",
    )
    robot_sub = parser.add_subparsers(
        dest="robot_command", metavar="ROBOT_COMMAND", parser_class=type(parser)
    )
    robot_sub.required = True
    serve = robot_sub.add_parser(
        "serve-sim",
        help="serve CupFinder as a real-time robot over ZeroMQ",
        description="Serve the CupFinder simulator as a robot speaking the qorl wire "
        "protocol (docs/protocol.md), in real time.",
    )
    serve.add_argument(
        "--bind",
        default="tcp://127.0.0.1:5555",
        help="ZeroMQ endpoint to bind (default: %(default)s)",
    )
    serve.add_argument(
        "--action-time",
        type=float,
        default=0.4,
        help="seconds of wall time per action (paper: about 0.4; default %(default)s)",
    )
    serve.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        help="divide the action time by this factor, for tests (default %(default)s)",
    )
    serve.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of the first episode's layout (default: fresh entropy)",
    )
    serve.add_argument(
        "--env",
        default="qorl/CupFinder-v0",
        help="Gymnasium id of the discrete env to serve (default: %(default)s)",
    )
    serve.add_argument(
        "--duration",
        type=float,
        default=None,
        help="stop after this many seconds (default: run until interrupted)",
    )
    serve.add_argument(
        "--trace",
        type=Path,
        default=None,
        metavar="FILE",
        help="append one JSON line per executed action to FILE (audit trail)",
    )
    serve.add_argument("--quiet", action="store_true", help="do not log events to stderr")
    serve.add_argument(
        "--perception",
        choices=("geometry", "camera"),
        default=None,
        help="CupFinder's visual cell from the scene geometry or from the rendered camera "
        "frame (default: the env's, geometry)",
    )
    serve.add_argument(
        "--target",
        type=Path,
        default=None,
        metavar="FILE",
        help="with --perception camera: detect this calibrated target (qorl vision "
        "calibrate) with the robust detector",
    )
    serve.set_defaults(func=run)


def vision_options(args: argparse.Namespace) -> dict[str, Any]:
    """The env's ``perception`` and ``vision_target`` from ``--perception``/``--target``."""
    from qorl.cli.vision import load_target

    kwargs: dict[str, Any] = {}
    if args.perception is not None:
        kwargs["perception"] = args.perception
    if args.target is not None:
        if args.perception != "camera":
            raise CliError("--target needs --perception camera")
        kwargs["vision_target"] = load_target(args.target)
    return kwargs


def run(args: argparse.Namespace) -> int:
    """Run ``qorl robot serve-sim``."""
    from qorl.realtime.protocol import MAX_ACTION_TIME
    from qorl.realtime.sim_server import SimServer, main_print

    if not 0 < args.action_time <= MAX_ACTION_TIME:  # also refuses nan
        raise CliError(
            f"--action-time must be in (0, {MAX_ACTION_TIME:g}] seconds, got {args.action_time}"
        )
    if not 0 < args.time_scale < float("inf"):
        raise CliError(f"--time-scale must be > 0, got {args.time_scale}")
    if args.seed is not None and args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    if args.duration is not None and args.duration <= 0:
        raise CliError(f"--duration must be > 0, got {args.duration}")
    env_kwargs = vision_options(args)
    try:
        import gymnasium

        env = gymnasium.make(args.env, **env_kwargs)
    except Exception as exc:  # unknown id, missing module
        raise CliError(f"--env {args.env!r}: {exc}") from None
    trace = None if args.trace is None else open(args.trace, "a", encoding="utf-8")
    try:
        server = SimServer(
            args.bind,
            env=env,
            action_time=args.action_time,
            time_scale=args.time_scale,
            seed=args.seed,
            log=None if args.quiet else main_print,
            trace=trace,
        )
    except BaseException:
        if trace is not None:
            trace.close()
        raise
    stop = False

    def _stop(signum: int, frame: FrameType | None) -> None:
        nonlocal stop
        stop = True

    previous = signal.signal(signal.SIGTERM, _stop)
    try:
        server.serve(should_stop=lambda: stop, max_seconds=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        server.close()
        if trace is not None:
            trace.close()
    if not args.quiet:
        print(
            f"serve-sim: handled {server.handled} messages, executed {server.executed} actions",
            file=sys.stderr,
        )
    return 0
