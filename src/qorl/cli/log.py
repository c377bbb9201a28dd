"""`qorl log export DIR --format mcap --out FILE`: an experience log as an MCAP file.

    qorl log export runs/rt1 --format mcap --out runs/rt1.mcap

Every logged step, voided intent, episode, checkpoint and event, and the run's
settings, on the channels of the live view (``qorl learn --foxglove``; see
``docs/hardware.md``). Needs the optional extra ``qorl[viz]``. A damaged log is one
line (exit code 2) and leaves no file behind.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from qorl.cli import CliError, command_group


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``qorl log`` (with its ``export`` sub-command) to ``sub``."""
    log_sub = command_group(
        sub,
        "log",
        help="experience logs of real-time runs (export)",
        description="Work with the experience log of a `qorl learn` run.",
    )
    export = log_sub.add_parser(
        "export",
        help="write a run's experience log to an MCAP file (Foxglove)",
        description="Write every logged step, voided intent, episode, checkpoint and "
        "event, and the run's settings, to an MCAP file with the channels of the live "
        "Foxglove view.",
    )
    export.add_argument("dir", type=Path, metavar="DIR", help="the run's --log directory")
    export.add_argument(
        "--format",
        choices=("mcap",),
        default="mcap",
        help="output format (default %(default)s)",
    )
    export.add_argument(
        "--out", required=True, type=Path, metavar="FILE", help="the file to write (replaced)"
    )
    export.set_defaults(func=run_export)


def run_export(args: argparse.Namespace) -> int:
    """Run ``qorl log export``."""
    from qorl.realtime.foxglove_sinks import MissingVizError
    from qorl.realtime.mcap_export import export_mcap

    if str(args.out).strip() in ("", "."):
        raise CliError(f"--out must name a file, got {str(args.out)!r}")
    try:
        summary = export_mcap(args.dir, args.out)
    except MissingVizError as exc:
        raise CliError(str(exc)) from None
    except OSError as exc:
        where = exc.filename or args.out
        raise CliError(f"cannot write {str(where)!r}: {exc.strerror or exc}") from None
    print(summary.describe(), file=sys.stderr)
    return 0
