"""`qorl log`: experience logs of real-time runs (export).

Work with the experience log of a qorl learn run: export writes every logged step,
voided intent, episode, checkpoint and event, and the run's settings, on the channels
of the live Foxglove view, to an MCAP file or a ROS 2 bag.

Example::

    qorl log export runs/rt1 --format mcap --out runs/rt1.mcap
    qorl log export runs/rt1 --format ros2 --out runs/rt1-bag

The channels are those of ``qorl learn --foxglove`` (see ``docs/hardware.md``). Needs
the optional extra ``qorl[viz]`` (MCAP) or ``qorl[rosbag]`` (ROS 2). A damaged log is
one line (exit code 2) and leaves nothing behind.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from qorl.cli._common import CliError, Subparsers, add_command, command_group


def register(sub: Subparsers) -> None:
    """Add ``qorl log`` (with its ``export`` sub-command) to ``sub``."""
    log_sub = command_group(sub, __name__)
    export = add_command(log_sub, run_export)
    export.add_argument("dir", type=Path, metavar="DIR", help="the run's --log directory")
    export.add_argument(
        "--format",
        choices=("mcap", "ros2"),
        default="mcap",
        help="mcap: one file (replaced if it exists); ros2: a rosbag2 directory, which "
        "must not exist yet (default %(default)s)",
    )
    export.add_argument(
        "--out", required=True, type=Path, metavar="PATH", help="the file or bag to write"
    )


def run_export(args: argparse.Namespace) -> int:
    """`qorl log export`: write a run's experience log to an MCAP file (Foxglove) or a ROS 2 bag.

    Writes every logged step, voided intent, episode, checkpoint and event, and the
    run's settings, to an MCAP file or a ROS 2 bag with the channels of the live
    Foxglove view.
    """
    from qorl.realtime.foxglove_sinks import MissingVizError
    from qorl.realtime.log_export import MissingRosbagsError, export_mcap, export_ros2

    if str(args.out).strip() in ("", "."):
        raise CliError(f"--out must name a file or a new directory, got {str(args.out)!r}")
    export = export_mcap if args.format == "mcap" else export_ros2
    try:
        summary = export(args.dir, args.out)
    except (MissingVizError, MissingRosbagsError) as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        where = exc.filename or args.out
        raise CliError(f"cannot write {str(where)!r}: {exc.strerror or exc}") from None
    print(summary.describe(), file=sys.stderr)
    return 0
