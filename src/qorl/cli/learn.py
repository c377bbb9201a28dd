"""`qorl learn --robot ADDRESS`: learn on a robot in real time (planning in its idle time).

Quasi-online real-time learning against a robot speaking the qorl wire protocol; every
interaction is logged durably.

Example::

    qorl robot serve-sim --bind tcp://127.0.0.1:5555 &          # or a real robot
    qorl learn --robot tcp://127.0.0.1:5555 --method ps+de+tr --interactions 4000 --log runs/rt1
    qorl learn --robot tcp://127.0.0.1:5555 --log runs/rt1 --resume --interactions 6000

Every interaction is committed to ``LOG/experience.sqlite`` before the next action is
chosen; ``--resume`` rebuilds the agent from the newest checkpoint plus the log and
continues (see ``docs/protocol.md`` and the "Real time" section of
``docs/architecture.md``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from qorl.cli._common import CliError, Subparsers, add_command, load_target, tensorboard_available

_METHODS = ("q", "dyna", "ps", "ps+de", "ps+de+tr", "ac-lambda")


def register(sub: Subparsers) -> None:
    """Add ``qorl learn`` to ``sub``."""
    p = add_command(sub, run)
    p.add_argument(
        "--robot",
        required=True,
        metavar="ADDRESS",
        help="robot endpoint, e.g. tcp://127.0.0.1:5555",
    )
    p.add_argument(
        "--keys",
        type=Path,
        default=None,
        metavar="DIR",
        help="the learner's key folder made by 'qorl robot keys' (KEYS/learner); needed "
        "for a robot off loopback",
    )
    p.add_argument(
        "--method",
        default=None,
        choices=_METHODS,
        help="learning method (default ps+de+tr; on --resume: the logged one)",
    )
    p.add_argument(
        "--interactions",
        type=int,
        default=4000,
        help="stop when the log holds this many interactions (default %(default)s)",
    )
    p.add_argument(
        "--settings",
        default=None,
        choices=("library", "paper"),
        help="the agent's settings: the library's scale-free defaults (docs/defaults.md) or "
        "the paper experiment's CupFinder values, which do better on CupFinder (default "
        "library; on --resume: the logged ones)",
    )
    p.add_argument("--log", required=True, type=Path, metavar="DIR", help="run directory")
    p.add_argument("--resume", action="store_true", help="continue the run in --log")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="agent seed of a new run (default 0; on --resume: the logged one)",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=2.0,
        help="seconds to wait for the robot beyond the action time, per attempt "
        "(default %(default)s)",
    )
    p.add_argument(
        "--reset-timeout",
        type=float,
        default=None,
        help="seconds to wait for the robot to answer a reset, per attempt "
        "(default: --timeout; raise it when an operator repositions the robot)",
    )
    p.add_argument(
        "--retries",
        type=int,
        default=5,
        help="re-sends of an unanswered request before giving up (default %(default)s)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int,
        default=100,
        help="save the agent every N interactions (default %(default)s)",
    )
    p.add_argument(
        "--plan-slice",
        type=float,
        default=0.0005,
        help="seconds per planner call between polls of the robot (default %(default)s)",
    )
    p.add_argument(
        "--max-backups",
        type=int,
        default=None,
        help="cap on backups while one action runs (default: all idle time)",
    )
    p.add_argument(
        "--sync",
        choices=("normal", "full"),
        default="normal",
        help="SQLite synchronous mode: normal survives kill -9, full also power loss "
        "(default %(default)s)",
    )
    p.add_argument(
        "--progress",
        choices=("auto", "bar", "lines", "none"),
        default="auto",
        help="live display: tqdm bar, a line every 100 steps, or none (default: bar on a tty)",
    )
    p.add_argument(
        "--tensorboard",
        default=None,
        metavar="DIR",
        help="also write TensorBoard scalars into DIR (needs qorl[tensorboard])",
    )
    p.add_argument(
        "--foxglove",
        nargs="?",
        const="",
        default=None,
        metavar="HOST:PORT",
        help="serve a live Foxglove view of the run (WebSocket; without an address on "
        "127.0.0.1:8765, loopback only; needs qorl[viz])",
    )
    p.add_argument(
        "--mcap",
        default=None,
        metavar="FILE",
        help="record the live view's channels into this MCAP file (needs qorl[viz])",
    )
    p.add_argument(
        "--target",
        type=Path,
        default=None,
        metavar="FILE",
        help="the calibrated vision target the robot detects (qorl vision calibrate): "
        "recorded with the run; a resumed run must keep it",
    )


def _agent_settings(method: str, settings: str, meta: dict[str, Any]) -> dict[str, Any]:
    """The agent keywords of a run: the ones its log records (``agent_config``), or for
    a new run (or one logged before the config was recorded) those of ``settings``.
    A logged run's ``"auto"`` epsilon keeps the factor it ran with."""
    from qorl.agents import compat

    logged = compat.logged_agent_settings(meta)
    if logged is not None:
        return logged
    if settings == "paper":
        from qorl.experiments.config import paper_agent_kwargs

        return paper_agent_kwargs(method)
    if not meta:
        return {}
    return compat.library_settings_0_2_0(method)  # logged by qorl 0.2.0


def _make_agent(
    method: str, n_states: int, n_actions: int, seed: int, settings: dict[str, Any]
) -> Any:
    from qorl.agents.registry import make_agent

    kwargs: dict[str, Any] = {"seed": seed, **settings}
    if method.endswith("+tr"):
        from qorl.envs.cupfinder.codec import task_spec

        task = task_spec()
        if n_states != task.n_observations:
            raise CliError(
                f"--method {method} needs CupFinder's {task.n_observations} observations "
                f"(robot has {n_states})"
            )
        kwargs["potential"] = task.potential
    return make_agent(method, n_states, n_actions, **kwargs)


def _robot_failure(exc: Exception, log: Any) -> str:
    """One line for a robot failure that ended the run, with what happens on --resume."""
    from qorl.realtime.robot import RobotRefused, RobotUnusable

    try:
        intent = log.intent()
        held = f"the log holds {log.count()} interactions"
    except Exception as log_exc:  # the log failed too: say so, keep the robot's error
        return f"{exc} (and the log cannot be read: {str(log_exc).splitlines()[0]})"
    if isinstance(exc, RobotRefused) and exc.code in ("stale_step", "step_conflict"):
        return (
            f"{exc} ({held}; the robot remembers this run's steps differently from the log: "
            "restart the robot, which then forgets this run, and --resume)"
        )
    if isinstance(exc, RobotUnusable):
        return f"{exc} ({held}; fix the robot, then --resume)"
    if intent is not None:
        return f"{exc} ({held}; step {intent.step} is pending: --resume re-sends or voids it)"
    return f"{exc} ({held}; --resume continues)"


def _vision_target(path: Path | None) -> dict[str, Any] | None:
    """The ``--target`` file's content, checked (recorded in the run's meta)."""
    if path is None:
        return None

    target = load_target(path).to_dict()
    target.pop("samples", None)  # what calibration saw; not what the states mean
    return target


def run(args: argparse.Namespace) -> int:
    """Run ``qorl learn``."""
    from qorl.realtime.experience_log import ExperienceLogError
    from qorl.realtime.learner import LostSteps

    try:
        return _learn(args)
    except (ExperienceLogError, LostSteps) as exc:
        raise CliError(str(exc)) from None
    except MemoryError:
        raise CliError(
            "out of memory (the robot's observation and action spaces are too large for "
            "this computer)"
        ) from None


def _learn(args: argparse.Namespace) -> int:
    from qorl.loop.callbacks import ProgressDisplay
    from qorl.realtime.experience_log import ExperienceLog
    from qorl.realtime.learner import (
        RealTimeConfig,
        RealTimeLearner,
        open_metrics,
        resume_agent,
        warm_up,
    )
    from qorl.realtime.protocol import PROTOCOL_VERSION
    from qorl.realtime.robot import RobotError
    from qorl.realtime.transport import load_learner_keys, require_keys_off_loopback
    from qorl.realtime.zmq_robot import RemoteRobot, validate_address

    validate_address(args.robot)
    keys = None if args.keys is None else load_learner_keys(args.keys)
    require_keys_off_loopback(args.robot, keys, "--robot")
    target = _vision_target(args.target)
    if str(args.log).strip() in ("", "."):
        raise CliError(f"--log must name a run directory, got {str(args.log)!r}")
    if args.interactions < 0:
        raise CliError(f"--interactions must be >= 0, got {args.interactions}")
    if args.seed is not None and args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    for flag, value in (("--timeout", args.timeout), ("--reset-timeout", args.reset_timeout)):
        if value is not None and not value > 0:  # also refuses nan
            raise CliError(f"{flag} must be > 0 seconds, got {value}")
    if args.retries < 0:
        raise CliError(f"--retries must be >= 0, got {args.retries}")
    if args.tensorboard is not None:
        from qorl.tensorboard import TensorBoardCallback

        tensorboard_available()
    sinks: Any = None
    if args.foxglove is not None or args.mcap is not None:
        from qorl.realtime.foxglove_sinks import MissingVizError
        from qorl.realtime.live_view import LiveView, Publisher, close_view, open_sinks

        try:
            sinks = open_sinks(args.foxglove, args.mcap)
        except MissingVizError as exc:
            raise CliError(str(exc)) from None
    config = RealTimeConfig(
        interactions=args.interactions,
        plan_slice=args.plan_slice,
        checkpoint_every=args.checkpoint_every,
        max_backups_per_action=args.max_backups,
    )
    exists = (args.log / "experience.sqlite").exists()
    try:
        if args.resume and not exists:
            raise CliError(f"--resume: {str(args.log)!r} holds no experience log to resume")
        log = ExperienceLog(args.log, synchronous=args.sync)
    except BaseException:
        if sinks is not None:
            sinks.close(discard=True)
        raise

    def say(text: str) -> None:
        print(f"[learn] {text}", file=sys.stderr, flush=True)

    robot: RemoteRobot | None = None
    display: ProgressDisplay | None = None
    board: Any = None
    view: Any = None
    try:
        meta = log.meta()
        if "method" not in meta:
            meta = {}
        if args.resume and not meta:
            raise CliError(
                f"--resume: {str(args.log)!r} holds no run to resume (its log is empty); "
                "start a run without --resume"
            )
        if not args.resume and (log.count() > 0 or log.intent() is not None or meta):
            raise CliError(
                f"{str(args.log)!r} already holds a run ({log.count()} interactions); "
                "pass --resume to continue it or choose another --log"
            )
        method = args.method or meta.get("method", "ps+de+tr")
        if args.resume and method != meta.get("method", method):
            raise CliError(f"--method {method} differs from the logged run's {meta['method']}")
        # runs logged before the option existed had the paper's values as their defaults
        logged_settings = meta.get("settings", "paper") if meta else None
        settings = args.settings or logged_settings or "library"
        if args.resume and logged_settings is not None and settings != logged_settings:
            raise CliError(
                f"--settings {settings} differs from the logged run's {logged_settings} "
                "(a resumed run keeps its settings; leave --settings out)"
            )
        if args.resume and args.seed is not None and args.seed != meta.get("seed", args.seed):
            raise CliError(
                f"--seed {args.seed} differs from the logged run's seed {meta['seed']} "
                "(a resumed run keeps its seed; leave --seed out)"
            )
        try:
            robot = RemoteRobot(
                args.robot,
                timeout=args.timeout,
                retries=args.retries,
                notify=say,
                reset_timeout=args.reset_timeout,
                keys=keys,
            )
        except RobotError as exc:
            raise CliError(str(exc)) from None
        if meta and (robot.n_observations, robot.n_actions) != (
            meta["n_observations"],
            meta["n_actions"],
        ):
            raise CliError(
                f"robot at {args.robot} has {robot.n_observations} observations and "
                f"{robot.n_actions} actions; the logged run had {meta['n_observations']} "
                f"and {meta['n_actions']}"
            )
        if args.resume and target is not None and target != meta.get("vision_target"):
            raise CliError(
                f"--target {str(args.target)!r} differs from the logged run's vision target "
                "(a resumed run keeps what its states mean; leave --target out)"
            )
        seed = int(meta.get("seed", 0 if args.seed is None else args.seed))
        agent_settings = _agent_settings(method, settings, meta)
        if not meta:
            # the agent's settings in full, so that a resume rebuilds the same agent
            # whatever the library's defaults are then
            agent_settings = _make_agent(
                method, robot.n_observations, robot.n_actions, seed, agent_settings
            ).get_config()
            log.set_meta(
                {
                    "method": method,
                    "settings": settings,
                    "agent_config": agent_settings,
                    "seed": seed,
                    "n_observations": robot.n_observations,
                    "n_actions": robot.n_actions,
                    "robot": args.robot,
                    "robot_name": robot.robot_name,
                    "protocol": PROTOCOL_VERSION,
                    "created": time.time(),
                    **({} if target is None else {"vision_target": target}),
                }
            )

        from qorl.agents.persistence import load_agent

        agent, replayed, ckpt = resume_agent(
            log,
            lambda: _make_agent(
                method, robot.n_observations, robot.n_actions, seed, agent_settings
            ),
            load_agent,
            say=say,
        )
        if args.resume:
            if replayed:
                agent.plan(
                    max_updates=config.resume_plan_budget * replayed,
                    deadline=time.perf_counter() + config.resume_plan_seconds,
                )
            where = "a fresh agent" if ckpt is None else f"the checkpoint at step {ckpt.step}"
            say(
                f"resuming {method} from {where} + {replayed} logged interactions "
                f"({log.count()} in the log)"
            )
            log.event(
                "resume",
                log.next_step(),
                f"checkpoint {None if ckpt is None else ckpt.step}, replayed {replayed}",
            )
        warm_up(
            lambda: _make_agent(
                method, robot.n_observations, robot.n_actions, seed, agent_settings
            ),
            robot.n_observations,
            robot.n_actions,
        )
        display = ProgressDisplay(args.progress, args.interactions, log.count())
        if args.tensorboard is not None:
            board = TensorBoardCallback(args.tensorboard)
        if sinks is not None:
            view = LiveView(Publisher(sinks, say=say), agent, log, say=say)
            view.start({**log.meta(), "run": log.run_id()})
            if sinks.port is not None:
                say(f"Foxglove view on ws://{sinks.host}:{sinks.port}")
        with open_metrics(args.log, say=say) as metrics:
            callbacks = [metrics, display] if board is None else [metrics, display, board]
            if view is not None:
                callbacks.append(view)
            learner = RealTimeLearner(robot, agent, log, config, callbacks=callbacks, say=say)
            try:
                summary = learner.run()
            except RobotError as exc:
                intent = log.intent()
                try:
                    log.event("error", None if intent is None else intent.step, str(exc))
                except Exception:  # the robot's error is the one to report
                    pass
                raise CliError(_robot_failure(exc, log)) from None
        display.close()
        display = None
        print(summary.describe(), file=sys.stderr)
        if sinks is not None:
            view_line, sinks = close_view(view, sinks), None
            say(f"Foxglove view: {view_line}")
        return 0
    finally:
        if sinks is not None:
            close_view(view, sinks)
        if display is not None:
            display.close()
        if board is not None:
            board.close()
        if robot is not None:
            robot.close()
        log.close()
