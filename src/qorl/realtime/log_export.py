"""An experience log as an MCAP file or a ROS 2 bag (``qorl log export DIR --format
mcap|ros2 --out PATH``).

:func:`log_messages` turns the log into the messages of the live view's channels
(:mod:`qorl.realtime.channels`), in the order of the run: the run's settings
(``/qorl/run``) first, then every completed interaction as one ``/qorl/step`` message
with the row's values, stamped with the learner's wall clock when its outcome was
committed, with the finished episodes (``/qorl/episode``), voided intents
(``/qorl/void``), checkpoints (``/qorl/checkpoint``) and events (``/qorl/event``)
between them. What happened between two steps (a void, a checkpoint, an event of that
step) is stamped with the time of the step before it and comes before the step it
precedes. The log is read through
:class:`~qorl.realtime.experience_log.ExperienceLog` (so a log of any earlier qorl
version is read as the learner reads it), row by row: memory stays flat for any log
length.

Two writers consume it:

* :func:`export_mcap`: JSON messages with JSON schemas, written with foxglove-sdk
  (``qorl[viz]``); Foxglove opens the file, and so does the ``mcap`` Python reader.
* :func:`export_ros2`: a rosbag2 directory (SQLite storage, metadata version 8) written
  with the pure-Python ``rosbags`` (``qorl[rosbag]``), one ``std_msgs/msg/String``
  topic per channel whose ``data`` is the same JSON, so ``ros2 bag`` tools and any
  rosbag2 reader see the run without qorl's message definitions.

Both write under a temporary name next to the output and rename it into place at the
end: a failure leaves no partial output.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qorl.realtime.channels import (
    CHECKPOINT,
    EPISODE,
    EVENT,
    RUN,
    STEP,
    VOID,
    EpisodeTracker,
    checkpoint_message,
    encode,
    event_message,
    run_message,
    step_message,
    void_message,
)
from qorl.realtime.experience_log import ExperienceLog
from qorl.realtime.foxglove_sinks import FoxgloveSinks, require_foxglove

#: How to install what :func:`export_ros2` needs.
ROSBAG_HINT = "pip install 'qorl[rosbag]'"


class MissingRosbagsError(ImportError):
    """The optional package behind ROS 2 bags (rosbags) is not installed."""


@dataclass
class ExportSummary:
    """What an export wrote (counted while :func:`log_messages` runs)."""

    path: Path
    counts: dict[str, int] = field(default_factory=dict)

    def describe(self) -> str:
        c = self.counts.get
        return (
            f"wrote {self.path}: {c(STEP, 0)} steps, {c(EPISODE, 0)} episodes, "
            f"{c(VOID, 0)} voided intents, {c(CHECKPOINT, 0)} checkpoints, {c(EVENT, 0)} events"
        )


def _ns(seconds: float) -> int:
    return max(0, int(round(seconds * 1e9)))


def log_messages(log: ExperienceLog) -> Iterator[tuple[str, dict[str, Any], int]]:
    """``(topic, message, log time in ns)`` of every channel, in the order of the run."""
    meta = log.meta()
    # what happens before step k, in the order of the run: voids of k, then the
    # checkpoint holding the steps < k, then the events recorded at k
    before: list[tuple[int, int, str, dict[str, Any]]] = []
    for v in log.voids():
        before.append((v.step, 0, VOID, void_message(v)))
    for c in log.checkpoints():
        before.append((c.step, 1, CHECKPOINT, checkpoint_message(c)))
    last_event_step = 0
    for i, (step, kind, detail) in enumerate(log.events()):
        at = last_event_step if step is None else int(step)
        last_event_step = at
        before.append((at, 2 + i, EVENT, event_message(step, kind, detail)))
    before.sort(key=lambda item: (item[0], item[1]))

    first = next(log.step_times(), None)
    start = _ns(first[2]) if first is not None else _ns(float(meta.get("created", 0.0)))
    if "created" in meta:
        start = min(start, _ns(float(meta["created"])))
    yield RUN, run_message(meta), start
    tracker = EpisodeTracker()
    pending = 0
    last_time = start
    times = log.step_times()
    for exp in log.experiences():
        step, _sent, observed = next(times)
        if step != exp.step:  # both read the same rows in the same order
            raise ValueError(f"experience log {str(log.path)!r} changed while it was exported")
        while pending < len(before) and before[pending][0] <= exp.step:
            _, _, topic, message = before[pending]
            yield topic, message, last_time
            pending += 1
        last_time = max(last_time, _ns(observed))
        message = step_message(exp)
        yield STEP, message, last_time
        for episode in tracker.add(message):
            yield EPISODE, episode, last_time
    for _, _, topic, message in before[pending:]:
        yield topic, message, last_time


def _open_log(log_dir: str | Path) -> ExperienceLog:
    directory = Path(log_dir)
    if not (directory / "experience.sqlite").is_file():
        raise ValueError(f"{str(directory)!r} holds no experience log (experience.sqlite)")
    return ExperienceLog(directory)


def export_mcap(log_dir: str | Path, out: str | Path) -> ExportSummary:
    """Write the experience log in ``log_dir`` to the MCAP file ``out`` (replacing it).

    Raises ValueError (one line: an
    :class:`~qorl.realtime.experience_log.ExperienceLogError` for a damaged or foreign
    log) if the log cannot be read or the file cannot be written; ``out`` is then
    untouched. :class:`~qorl.realtime.foxglove_sinks.MissingVizError` if foxglove-sdk
    is not installed.
    """
    require_foxglove()
    summary = ExportSummary(Path(out))
    log = _open_log(log_dir)
    try:
        sinks = FoxgloveSinks(mcap=summary.path, replace=True)
        try:
            for topic, message, log_time in log_messages(log):
                summary.counts[topic] = summary.counts.get(topic, 0) + 1
                if topic == RUN:
                    sinks.log_run(message, log_time)
                else:
                    sinks.log(topic, encode(message), log_time)
        except BaseException:
            sinks.close(discard=True)
            raise
        sinks.close()
        return summary
    finally:
        log.close()


def export_ros2(log_dir: str | Path, out: str | Path) -> ExportSummary:
    """Write the experience log in ``log_dir`` as a ROS 2 bag, the new directory ``out``.

    ValueError (one line) for a damaged log, an existing ``out`` or a missing parent
    folder; :class:`MissingRosbagsError` if rosbags is not installed.
    """
    try:
        from rosbags.rosbag2 import Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise MissingRosbagsError(
            f"ROS 2 bags need the optional package rosbags: {ROSBAG_HINT}"
        ) from None
    summary = ExportSummary(Path(out))
    if summary.path.exists():
        raise ValueError(f"{str(summary.path)!r} exists; a ROS 2 bag is a new directory")
    if not summary.path.parent.is_dir():
        raise ValueError(f"the folder of {str(summary.path)!r} does not exist")
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    string = typestore.types["std_msgs/msg/String"]
    part = summary.path.with_name(f".{summary.path.name}.{os.getpid()}.part")
    shutil.rmtree(part, ignore_errors=True)
    log = _open_log(log_dir)
    try:
        try:
            with Writer(part, version=8) as writer:
                connections: dict[str, Any] = {}
                for topic, message, log_time in log_messages(log):
                    summary.counts[topic] = summary.counts.get(topic, 0) + 1
                    if topic not in connections:
                        connections[topic] = writer.add_connection(
                            topic, "std_msgs/msg/String", typestore=typestore
                        )
                    data = typestore.serialize_cdr(
                        string(data=encode(message).decode("utf-8")), "std_msgs/msg/String"
                    )
                    writer.write(connections[topic], log_time, data)
            os.replace(part, summary.path)
        except BaseException:
            shutil.rmtree(part, ignore_errors=True)
            raise
        return summary
    finally:
        log.close()
