"""Callbacks that work in both loops: the run summary, the metrics file, a live display.

Each is a :class:`qorl.loop.steps.Callback`, so the simulated loop
(:func:`qorl.training.train`) and the real-time learner
(:class:`qorl.realtime.learner.RealTimeLearner`) take them alike. In real time a
:class:`~qorl.loop.steps.Transition` carries :class:`~qorl.loop.steps.StepMetrics`
(decision latency, backups while the action ran, idle-time utilisation); in simulation
it carries none, and what needs a clock of the robot is left out. TensorBoard logging
is the fourth such callback (:class:`qorl.tensorboard.TensorBoardCallback`).

Memory stays flat over any run length: the summary keeps running totals and a
fixed-size latency histogram, the display recent windows, and the metrics file is
rotated.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from qorl.agents.base import Agent
from qorl.loop.steps import Callback, Transition


class LatencyHistogram:
    """Decision latencies in fixed log-spaced bins: percentiles to within 0.5 %, in
    constant memory (1 us to 100 s; values outside are clamped into the end bins)."""

    LOW = 1e-6
    HIGH = 100.0
    RATIO = 1.01

    def __init__(self) -> None:
        self._log_ratio = math.log(self.RATIO)
        n_bins = int(math.ceil(math.log(self.HIGH / self.LOW) / self._log_ratio)) + 1
        self.counts = np.zeros(n_bins, dtype=np.int64)
        self.count = 0
        self.max = 0.0

    def add(self, seconds: float) -> None:
        k = int(math.log(max(seconds, self.LOW) / self.LOW) / self._log_ratio)
        self.counts[min(k, self.counts.size - 1)] += 1
        self.count += 1
        self.max = max(self.max, seconds)

    def percentile(self, q: float) -> float | None:
        """The ``q``-th percentile (0..100) in seconds (bin centre), None if empty."""
        if self.count == 0:
            return None
        rank = max(1, int(math.ceil(q / 100.0 * self.count)))
        k = int(np.searchsorted(np.cumsum(self.counts), rank))
        return min(self.LOW * self.RATIO ** (k + 0.5), self.max)


@dataclass
class RunSummary(Callback):
    """What a run did, in running totals (constant memory), and its one-line summary.

    As a callback it counts the interactions, episodes, targets (terminal steps with a
    positive reward), backups and, in real time, latencies and idle-time utilisation;
    the real-time learner adds what only it knows (the log's total, voided intents,
    the robot's re-sends and restarts).
    """

    interactions: int = 0
    total_interactions: int = 0
    episodes: int = 0
    targets: int = 0
    updates: int = 0
    backups: int = 0
    voided: int = 0
    resent: int = 0
    ignored: int = 0
    robot_restarts: int = 0
    bad_replies: int = 0
    #: backups done while actions ran (the sum over this run's interactions)
    action_backups: int = 0
    utilisation_sum: float = 0.0
    latency: LatencyHistogram = field(default_factory=LatencyHistogram)

    def on_step(self, agent: Agent, transition: Transition) -> bool | None:
        t = transition
        self.interactions += 1
        self.total_interactions = t.interaction
        self.backups += t.value_updates
        self.action_backups += t.value_updates
        self.updates = int(agent.updates)
        m = t.metrics
        if m is not None:
            self.utilisation_sum += m.utilisation
            if m.latency is not None:
                self.latency.add(m.latency)
        if t.terminated or t.truncated:
            self.episodes += 1
            self.targets += int(t.terminated and t.reward > 0)
        return None

    def percentile_latency(self, q: float) -> float | None:
        return self.latency.percentile(q)

    def describe(self) -> str:
        p50, p99 = self.percentile_latency(50), self.percentile_latency(99)
        lat = (
            "n/a"
            if p50 is None or p99 is None
            else f"p50 {p50 * 1e3:.3f} ms, p99 {p99 * 1e3:.3f} ms"
        )
        bpa = self.action_backups / self.interactions if self.interactions else 0.0
        util = self.utilisation_sum / self.interactions if self.interactions else 0.0
        return (
            f"{self.interactions} interactions this run ({self.total_interactions} in the log), "
            f"{self.episodes} episodes ended, {self.targets} reached the target; "
            f"decision latency {lat}; {bpa:.0f} backups/action, idle-time utilisation {util:.0%}; "
            f"{self.updates} value updates in total; {self.voided} voided intents; "
            f"{self.resent} requests re-sent, {self.ignored} late or duplicate replies ignored, "
            f"{self.bad_replies} bad replies dropped, {self.robot_restarts} robot restarts"
        )


def metrics_line(transition: Transition) -> str:
    """One compact JSON object for ``transition``: its :class:`StepMetrics` (real
    time), or its scalar fields (simulation); floats rounded to 9 digits."""
    m = transition.metrics
    if m is not None:
        values: dict[str, Any] = asdict(m)
    else:
        values = {k: v for k, v in asdict(transition).items() if k not in ("info", "metrics")}
    return json.dumps(
        {k: round(v, 9) if isinstance(v, float) else v for k, v in values.items()},
        separators=(",", ":"),
    )


class MetricsLog(Callback):
    """``DIR/metrics.jsonl``, one compact JSON object per interaction, rotated.

    As a callback it writes :func:`metrics_line` of every transition. When the file
    exceeds ``max_bytes`` it becomes ``metrics.jsonl.1`` (replacing the previous one)
    and a new file starts, so the metrics of a run of any length take at most about
    ``2 * max_bytes`` on disk. Metrics are best effort: if the file cannot be written
    (a full disk), one notice goes to ``say`` and writing stops; the experience log,
    which the run depends on, reports its own errors.
    """

    def __init__(
        self,
        directory: Path,
        *,
        max_bytes: int = 32 << 20,
        say: Any = None,
    ) -> None:
        if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 1024:
            raise ValueError(f"max_bytes must be an int >= 1024, got {max_bytes!r}")
        self.path = Path(directory) / "metrics.jsonl"
        self.max_bytes = max_bytes
        self._say = say
        self._fh: TextIO | None = open(self.path, "a", encoding="utf-8")
        self._size = self._fh.tell()
        self.rotations = 0

    def on_step(self, agent: Agent, transition: Transition) -> bool | None:
        self.write(metrics_line(transition))
        return None

    def write(self, line: str) -> None:
        fh = self._fh
        if fh is None:
            return
        try:
            fh.write(line)
            fh.write("\n")
            fh.flush()
            self._size += len(line) + 1
            if self._size >= self.max_bytes:
                fh.close()
                os.replace(self.path, self.path.with_name(self.path.name + ".1"))
                self._fh = open(self.path, "a", encoding="utf-8")
                self._size = 0
                self.rotations += 1
        except OSError as exc:
            self.close()
            if self._say is not None:
                self._say(
                    f"cannot write {self.path} any more ({exc.strerror or exc}); "
                    "metrics stopped, learning goes on"
                )

    def close(self) -> None:
        if self._fh is not None:
            try:
                self._fh.close()
            except OSError:
                pass
            self._fh = None

    def __enter__(self) -> MetricsLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ProgressDisplay(Callback):
    """Live progress on stderr: decision latency p50/p99, backups per action,
    idle-time utilisation (real time), episode and value updates.

    ``mode``: ``"bar"`` (a tqdm bar of ``total`` interactions, from ``initial``),
    ``"lines"`` (a line every 100 interactions, starting with ``prefix``), ``"none"``,
    or ``"auto"`` (bar on a terminal, else lines). Only recent windows are kept.
    """

    def __init__(self, mode: str, total: int, initial: int = 0, *, prefix: str = "[learn]") -> None:
        if mode == "auto":
            mode = "bar" if sys.stderr.isatty() else "lines"
        if mode not in ("bar", "lines", "none"):
            raise ValueError(f"mode must be auto, bar, lines or none, got {mode!r}")
        self.mode = mode
        self.prefix = prefix
        self.latencies: deque[float] = deque(maxlen=500)
        self.backups: deque[int] = deque(maxlen=100)
        self.util: deque[float] = deque(maxlen=100)
        self.count = initial
        self.bar: Any = None
        self._last = 0.0
        if mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, initial=initial, unit="act", file=sys.stderr, dynamic_ncols=True
            )

    def text(self) -> str:
        lat = np.asarray(self.latencies) * 1e3
        lat_s = (
            f"lat p50 {np.percentile(lat, 50):.2f} p99 {np.percentile(lat, 99):.2f} ms"
            if lat.size
            else "lat -"
        )
        bpa = float(np.mean(self.backups)) if self.backups else 0.0
        util = float(np.mean(self.util)) if self.util else 0.0
        return f"{lat_s} | {bpa:.0f} backups/act | idle used {util:.0%}"

    def on_step(self, agent: Agent, transition: Transition) -> bool | None:
        t, m = transition, transition.metrics
        self.count += 1
        if m is not None:
            if m.latency is not None:
                self.latencies.append(m.latency)
            self.util.append(m.utilisation)
            updates = m.updates
        else:
            updates = int(agent.updates)
        self.backups.append(t.value_updates)
        now = time.monotonic()
        if self.bar is not None:
            self.bar.update(1)
            if now - self._last > 0.25:
                self.bar.set_postfix_str(
                    f"ep {t.episode} | {self.text()} | {updates} updates", refresh=False
                )
                self._last = now
        elif self.mode == "lines" and self.count % 100 == 0:
            print(
                f"{self.prefix} step {t.interaction} ep {t.episode} | {self.text()} | "
                f"{updates} updates",
                file=sys.stderr,
                flush=True,
            )
        return None

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


__all__ = ["LatencyHistogram", "MetricsLog", "ProgressDisplay", "RunSummary", "metrics_line"]
