"""`qorl robot`: robots for real-time learning (serve-sim, keys).

Robots for quasi-online real-time learning: serve-sim serves the CupFinder simulator as
a robot, keys makes the key pairs of the robot and the learner for their link.

Example::

    qorl robot serve-sim --bind tcp://127.0.0.1:5555 --action-time 0.4 --time-scale 1 --seed 0
    qorl robot keys KEYS      # KEYS/robot (for the robot), KEYS/learner (for the learner)
    qorl robot serve-sim --bind tcp://192.168.1.20:5555 --keys KEYS/robot

Each action takes ``--action-time / --time-scale`` seconds of wall time; the robot
acts only on command (see ``docs/protocol.md``). Stop it with Ctrl-C or SIGTERM.
A bind address other than loopback needs ``--keys`` (CURVE: only the listed learners
connect, and the link is encrypted; :mod:`qorl.realtime.transport`).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import Any

from qorl.cli._common import CliError, Subparsers, add_command, command_group, load_target


def register(sub: Subparsers) -> None:
    """Add ``qorl robot`` (with its ``serve-sim`` and ``keys`` sub-commands) to ``sub``."""
    robot_sub = command_group(sub, __name__)
    serve = add_command(robot_sub, run)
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
    serve.add_argument(
        "--keys",
        type=Path,
        default=None,
        metavar="DIR",
        help="the robot's key folder made by 'qorl robot keys' (KEYS/robot): only learners "
        "whose public key is in DIR/allowed connect; needed off loopback",
    )
    serve.add_argument(
        "--max-peers",
        type=int,
        default=None,
        help="most clients served at a time (default: 16)",
    )
    serve.add_argument(
        "--max-rate",
        type=float,
        default=None,
        help="most requests per second from one client (default: 20 times what a "
        "learner needs at this action time, at least 100)",
    )
    serve.add_argument("--quiet", action="store_true", help="do not log events to stderr")
    serve.add_argument(
        "--scene",
        action="store_true",
        help="send the arena's scene and the sensor readings with each observation "
        "(the optional 'extras', shown by qorl learn --foxglove)",
    )
    serve.add_argument(
        "--camera", action="store_true", help="with --scene: also the camera frame (JPEG)"
    )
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
    keys = add_command(robot_sub, run_keys)
    keys.add_argument("dir", type=Path, metavar="DIR", help="folder to write the keys into")


def run_keys(args: argparse.Namespace) -> int:
    """`qorl robot keys`: make the CURVE key pairs of a robot and a learner.

    Writes a robot and a learner key pair (ZeroMQ CURVE certificates) into DIR/robot (the
    robot's secret key, the learner's public key in allowed/) and DIR/learner (the
    learner's secret key, the robot's public key). Copy each folder to its machine; serve
    with --keys DIR/robot, learn with --keys DIR/learner.
    """
    from qorl.realtime.transport import make_keys

    robot_dir, learner_dir = make_keys(args.dir)
    print(f"robot keys:   {robot_dir}  (serve with --keys {robot_dir})")
    print(f"learner keys: {learner_dir}  (learn with --keys {learner_dir})")
    print("the *.key_secret files are secret: copy each folder only to its own machine")
    return 0


def vision_options(args: argparse.Namespace) -> dict[str, Any]:
    """The env's ``perception`` and ``vision_target`` from ``--perception``/``--target``."""

    kwargs: dict[str, Any] = {}
    if args.perception is not None:
        kwargs["perception"] = args.perception
    if args.target is not None:
        if args.perception != "camera":
            raise CliError("--target needs --perception camera")
        kwargs["vision_target"] = load_target(args.target)
    return kwargs


def run(args: argparse.Namespace) -> int:
    """`qorl robot serve-sim`: serve CupFinder as a real-time robot over ZeroMQ.

    Serves the CupFinder simulator as a robot speaking the qorl wire protocol
    (docs/protocol.md), in real time.
    """
    from qorl.realtime.protocol import MAX_ACTION_TIME
    from qorl.realtime.robot_server import RobotServer, main_print
    from qorl.realtime.transport import load_robot_keys, require_keys_off_loopback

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
    if args.max_peers is not None and args.max_peers < 1:
        raise CliError(f"--max-peers must be >= 1, got {args.max_peers}")
    if args.max_rate is not None and not 0 < args.max_rate < float("inf"):
        raise CliError(f"--max-rate must be > 0, got {args.max_rate}")
    keys = None if args.keys is None else load_robot_keys(args.keys)
    require_keys_off_loopback(args.bind, keys, "--bind")
    if args.camera and not args.scene:
        raise CliError("--camera needs --scene")
    env_kwargs = vision_options(args)
    try:
        import gymnasium

        env = gymnasium.make(args.env, **env_kwargs)
    except Exception as exc:  # unknown id, missing module
        raise CliError(f"--env {args.env!r}: {exc}") from None
    trace = None if args.trace is None else open(args.trace, "a", encoding="utf-8")
    try:
        server = RobotServer(
            args.bind,
            env=env,
            action_time=args.action_time,
            time_scale=args.time_scale,
            seed=args.seed,
            log=None if args.quiet else main_print,
            trace=trace,
            keys=keys,
            max_peers=args.max_peers or 0,
            max_rate=args.max_rate,
            scene=args.scene,
            camera=args.camera,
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
