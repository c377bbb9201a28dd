"""An experience log as an MCAP file (``qorl log export DIR --format mcap --out FILE``).

Every completed interaction of the log becomes one ``/qorl/step`` message with the
row's values, stamped with the learner's wall clock when its outcome was committed;
the finished episodes (``/qorl/episode``), voided intents (``/qorl/void``),
checkpoints (``/qorl/checkpoint``), events (``/qorl/event``) and the run's settings
(``/qorl/run``, once, at the start) go with it, on the channels and schemas the live
view uses (:mod:`qorl.realtime.channels`). Foxglove opens the file; so does the
``mcap`` Python reader (``mcap.reader.make_reader``), the messages being JSON.

What happened between two steps (a void, a checkpoint, an event of that step) is
stamped with the time of the step before it, and written before the step it precedes,
so the file plays back in the order of the run. The log is read through
:class:`~qorl.realtime.experience_log.ExperienceLog` (so a log of any earlier qorl
version is read as the learner reads it), row by row: memory stays flat for any log
length. The file is written under a temporary name next to ``out`` and renamed into
place at the end: a failure leaves no partial file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from qorl.realtime.channels import (
    CHECKPOINT,
    EPISODE,
    EVENT,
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


@dataclass(frozen=True)
class ExportSummary:
    """What :func:`export_mcap` wrote."""

    path: Path
    steps: int
    episodes: int
    voids: int
    checkpoints: int
    events: int

    def describe(self) -> str:
        return (
            f"wrote {self.path}: {self.steps} steps, {self.episodes} episodes, "
            f"{self.voids} voided intents, {self.checkpoints} checkpoints, {self.events} events"
        )


def _ns(seconds: float) -> int:
    return max(0, int(round(seconds * 1e9)))


def export_mcap(log_dir: str | Path, out: str | Path) -> ExportSummary:
    """Write the experience log in ``log_dir`` to the MCAP file ``out`` (replacing it).

    Raises ValueError (one line: an
    :class:`~qorl.realtime.experience_log.ExperienceLogError` for a damaged or foreign
    log) if the log cannot be read or the file cannot be written; ``out`` is then
    untouched. :class:`~qorl.realtime.foxglove_sinks.MissingVizError` if foxglove-sdk
    is not installed.
    """
    directory = Path(log_dir)
    if not (directory / "experience.sqlite").is_file():
        raise ValueError(f"{str(directory)!r} holds no experience log (experience.sqlite)")
    out_path = Path(out)
    require_foxglove()
    log = ExperienceLog(directory)
    try:
        meta = log.meta()
        checkpoints = log.checkpoints()
        voids = log.voids()
        events = log.events()
        sinks = FoxgloveSinks(mcap=out_path, replace=True)
        try:
            summary = _write(log, sinks, meta, checkpoints, voids, events, out_path)
        except BaseException:
            sinks.close(discard=True)
            raise
        sinks.close()
        return summary
    finally:
        log.close()


def _write(
    log: ExperienceLog,
    sinks: FoxgloveSinks,
    meta: dict[str, Any],
    checkpoints: list[Any],
    voids: list[Any],
    events: list[tuple[int | None, str, str]],
    out: Path,
) -> ExportSummary:
    # what happens before step k, in the order of the run: voids of k, then the
    # checkpoint holding the steps < k, then the events recorded at k
    before: list[tuple[int, int, str, dict[str, Any]]] = []
    for v in voids:
        before.append((v.step, 0, VOID, void_message(v)))
    for c in checkpoints:
        before.append((c.step, 1, CHECKPOINT, checkpoint_message(c)))
    last_event_step = 0
    for i, (step, kind, detail) in enumerate(events):
        at = last_event_step if step is None else int(step)
        last_event_step = at
        before.append((at, 2 + i, EVENT, event_message(step, kind, detail)))
    before.sort(key=lambda item: (item[0], item[1]))

    times = log.step_times()
    first = next(log.step_times(), None)
    start = _ns(first[2]) if first is not None else _ns(float(meta.get("created", 0.0)))
    if "created" in meta:
        start = min(start, _ns(float(meta["created"])))
    sinks.log_run(run_message({**meta, "run": meta.get("run", "")}), start)
    tracker = EpisodeTracker()
    pending = 0
    last_time = start
    n_steps = n_episodes = 0
    for exp in log.experiences():
        step, _sent, observed = next(times)
        if step != exp.step:  # both read the same rows in the same order
            raise ValueError(f"experience log {str(log.path)!r} changed while it was exported")
        while pending < len(before) and before[pending][0] <= exp.step:
            _, _, topic, message = before[pending]
            sinks.log(topic, encode(message), last_time)
            pending += 1
        last_time = max(last_time, _ns(observed))
        message = step_message(exp)
        sinks.log(STEP, encode(message), last_time)
        n_steps += 1
        for episode in tracker.add(message):
            sinks.log(EPISODE, encode(episode), last_time)
            n_episodes += 1
    for _, _, topic, message in before[pending:]:
        sinks.log(topic, encode(message), last_time)
    return ExportSummary(out, n_steps, n_episodes, len(voids), len(checkpoints), len(events))
