"""The live view of a real-time run: ``qorl learn --foxglove [HOST:PORT]`` / ``--mcap FILE``.

:class:`LiveView` is a per-step hook of the real-time learner (called with each
step's :class:`~qorl.realtime.learner.StepMetrics`, in the idle time, after the next
action was sent). For each completed step it publishes ``/qorl/step`` (the log's row),
``/qorl/timing`` (the loop's metrics) and ``/qorl/decision`` (Q, the behaviour
policy and directed exploration's bonus in the state where the agent just chose),
and ``/qorl/episode`` when an episode ends (:mod:`qorl.realtime.channels`); the run's
settings once, at the start.

Publishing never blocks the control loop: the hook only builds small dictionaries and
hands them, one batch per step, to a :class:`Publisher`, whose bounded queue is
emptied by its own thread (JSON encoding and the Foxglove SDK's ``log`` happen
there). When the queue is full -- a sink that cannot keep up -- the batch is dropped
and counted, never waited for. Behind it the SDK keeps a bounded backlog per client
(:data:`~qorl.realtime.foxglove_sinks.CLIENT_BACKLOG`), so a stalled client costs
bounded memory and delays nobody.

Time stamps are the learner's wall clock when the hook runs (nanoseconds since the
epoch); the log's own times are what ``qorl log export`` uses.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from qorl.loop.steps import Callback
from qorl.realtime.channels import (
    CAMERA,
    DECISION,
    EPISODE,
    READINGS,
    SCENE,
    STEP,
    TIMING,
    EpisodeTracker,
    decision_message,
    encode,
    run_message,
    step_message,
    timing_message,
)

#: Batches (one per step) the publisher queue holds before new ones are dropped.
QUEUE_BATCHES = 256
#: Largest state-action table whose full behaviour policy is computed to read one row
#: of it (strategies without a per-state form; CupFinder's table is 189 x 4).
_FULL_POLICY_LIMIT = 1_000_000

#: One message: (topic, body, log time in ns). ``topic`` None: the run's settings;
#: ``/qorl/scene`` and ``/qorl/camera``: an ``extras`` scene or image.
Item = tuple[str | None, Mapping[str, Any], int]


class Publisher:
    """A bounded queue of message batches and the thread that publishes them.

    Args:
        sink: has ``log(topic, data: bytes, log_time)`` and ``log_run(message,
            log_time)`` (:class:`~qorl.realtime.foxglove_sinks.FoxgloveSinks`); called
            from the publisher's thread only.
        maxsize: batches the queue holds; :meth:`offer` drops a batch when it is full.
        say: receives one line if the sink fails (publishing then stops; learning
            goes on).
    """

    def __init__(
        self, sink: Any, *, maxsize: int = QUEUE_BATCHES, say: Callable[[str], None] | None = None
    ) -> None:
        if isinstance(maxsize, bool) or not isinstance(maxsize, int) or maxsize < 1:
            raise ValueError(f"maxsize must be an int >= 1, got {maxsize!r}")
        self.sink = sink
        self._queue: queue.Queue[list[Item] | None] = queue.Queue(maxsize)
        self._say = say
        self.offered = 0
        self.dropped = 0
        self.published = 0
        self.failed: str | None = None
        self._thread = threading.Thread(target=self._run, name="qorl-foxglove", daemon=True)
        self._thread.start()

    def offer(self, batch: list[Item]) -> bool:
        """Queue ``batch`` for publishing without waiting; False (and counted as
        dropped) if the queue is full or publishing has stopped."""
        self.offered += len(batch)
        if self.failed is None:
            try:
                self._queue.put_nowait(batch)
                return True
            except queue.Full:
                pass
        self.dropped += len(batch)
        return False

    def _run(self) -> None:
        sink = self.sink
        while True:
            batch = self._queue.get()
            if batch is None:
                return
            if self.failed is not None:
                continue
            try:
                for topic, message, log_time in batch:
                    if topic is None:
                        sink.log_run(message, log_time)
                    elif topic == SCENE:
                        sink.log_scene(message, log_time)
                    elif topic == CAMERA:
                        sink.log_image(message, log_time)
                    else:
                        sink.log(topic, encode(message), log_time)
                    self.published += 1
            except Exception as exc:  # a sink failure must not end the run
                self.failed = f"{type(exc).__name__}: {exc}"
                if self._say is not None:
                    self._say(f"the Foxglove view stopped ({self.failed}); learning goes on")

    def close(self, timeout: float = 5.0) -> bool:
        """Publish what is queued (for at most ``timeout`` seconds), then stop the
        thread; True if it stopped in time (a stuck sink is abandoned: the thread is a
        daemon)."""
        deadline = time.monotonic() + timeout
        while self._thread.is_alive():
            try:
                self._queue.put(None, timeout=0.05)
                break
            except queue.Full:
                if time.monotonic() >= deadline:
                    return False
        self._thread.join(max(0.0, deadline - time.monotonic()))
        return not self._thread.is_alive()

    def describe(self) -> str:
        """One line for the run's summary."""
        return f"{self.published} messages published, {self.dropped} dropped (queue full)" + (
            "" if self.failed is None else f"; stopped: {self.failed}"
        )


def policy_row(agent: Any, s: int) -> tuple[Any, Any | None, Any | None]:
    """``(Q(s, .), probabilities, bonus)`` of ``agent`` in state ``s`` now.

    The probabilities are the agent's behaviour policy in ``s``, the distribution
    ``act`` draws from (``Agent.action_probabilities``; None for a table larger than
    :data:`_FULL_POLICY_LIMIT` pairs, whose snapshot would cost too much idle time);
    ``bonus`` is directed exploration's epsilon*sqrt(m/n) per action (None for an
    explorer without one).
    """
    q_row = np.array(agent.q[s], dtype=np.float64)
    values_of = getattr(getattr(agent, "explorer", None), "exploration_values", None)
    bonus = None if not callable(values_of) else values_of(q_row, s) - q_row
    probabilities = None
    if agent.n_states * agent.n_actions <= _FULL_POLICY_LIMIT:
        probabilities = agent.action_probabilities()[s]
    return q_row, probabilities, bonus


class LiveView(Callback):
    """Publish a real-time run on the Foxglove channels (see the module docstring).

    Args:
        publisher: the run's :class:`Publisher`.
        agent: the learning agent (Q, exploration counters are read in the idle time).
        log: the run's :class:`~qorl.realtime.experience_log.ExperienceLog` (the step's
            row and the open intent are read from it).
        say: receives one line if building the messages fails: the view then stops,
            learning goes on.

    A :class:`qorl.loop.steps.Callback` of the real-time learner: call :meth:`start`
    once the run's settings are in the log and pass the view among the learner's
    ``callbacks``. ``on_training_start`` watches the robot for what it sends in
    ``extras`` (:meth:`watch`); ``on_step`` publishes the step (calling the view with a
    step's ``StepMetrics`` does the same).
    """

    def __init__(
        self,
        publisher: Publisher,
        agent: Any,
        log: Any,
        *,
        say: Callable[[str], None] | None = None,
    ) -> None:
        self.publisher = publisher
        self.agent = agent
        self.log = log
        self._say = say
        self.failed: str | None = None
        self._episodes = EpisodeTracker()
        self._updates: int | None = None
        # results with extras received since the last step's hook (a step and a reset)
        self._extras: deque[Any] = deque(maxlen=4)

    def watch(self, robot: Any) -> None:
        """Keep the results of ``robot.poll`` that carry ``extras`` (a reference is
        stored on the decision path; they are published in the idle time)."""
        poll = robot.poll
        keep = self._extras.append

        def watched(timeout: float = 0.0) -> Any:
            result = poll(timeout)
            if result is not None and result.extras is not None:
                keep(result)
            return result

        robot.poll = watched

    def start(self, meta: Mapping[str, Any]) -> None:
        """Publish the run's settings (``/qorl/run``)."""
        self._updates = int(self.agent.updates)
        self.publisher.offer([(None, run_message(meta), time.time_ns())])

    def on_training_start(self, agent: Any, env: Any, state: Any) -> None:
        if callable(getattr(env, "poll", None)) and not getattr(env, "_qorl_watched", False):
            self.watch(env)
            env._qorl_watched = True

    def on_step(self, agent: Any, transition: Any) -> bool | None:
        if transition.metrics is not None:
            self(transition.metrics)
        return None

    def __call__(self, metrics: Any) -> None:
        if self.failed is not None:
            return
        try:
            self._publish(metrics)
        except Exception as exc:  # the view must never end a run
            self.failed = f"{type(exc).__name__}: {exc}"
            if self._say is not None:
                self._say(f"the Foxglove view stopped ({self.failed}); learning goes on")

    def _publish(self, metrics: Any) -> None:
        now = time.time_ns()
        batch: list[Item] = []
        rows = self.log.experiences(metrics.step)
        try:
            exp = next(rows, None)
        finally:
            rows.close()
        if exp is not None and exp.step == metrics.step:
            step = step_message(exp)
            batch.append((STEP, step, now))
            for episode in self._episodes.add(step):
                batch.append((EPISODE, episode, now))
        updates = int(metrics.updates)
        since = updates - (updates if self._updates is None else self._updates)
        self._updates = updates
        batch.append((TIMING, timing_message(metrics, since), now))
        intent = self.log.intent()
        if intent is not None and intent.step > metrics.step:
            q_row, probabilities, bonus = policy_row(self.agent, intent.s)
            batch.append(
                (
                    DECISION,
                    decision_message(intent.step, intent.s, intent.a, q_row, probabilities, bonus),
                    now,
                )
            )
        while self._extras:
            result = self._extras.popleft()
            extras = result.extras
            at = now if "t" not in extras else max(0, int(extras["t"] * 1e9))
            if "readings" in extras:
                batch.append((READINGS, {"step": result.step, "readings": extras["readings"]}, at))
            if "scene" in extras:
                batch.append((SCENE, extras["scene"], at))
            if "image" in extras:
                batch.append((CAMERA, extras["image"], at))
        self.publisher.offer(batch)


def open_sinks(server: str | None, mcap: str | None) -> Any:
    """The :class:`~qorl.realtime.foxglove_sinks.FoxgloveSinks` of ``--foxglove HOST:PORT``
    and ``--mcap FILE`` (either may be None, not both); ValueError (one line) for a bad
    address, a busy port or an unusable file; MissingVizError without the extra."""
    from qorl.realtime.foxglove_sinks import FoxgloveSinks, parse_endpoint

    return FoxgloveSinks(
        server=None if server is None else parse_endpoint(server),
        mcap=None if mcap is None else mcap,
    )


def close_view(view: LiveView | None, sinks: Any) -> str | None:
    """Publish what is queued, stop the server, finish the MCAP file; the summary line
    (None without a view)."""
    line = None
    if view is not None:
        view.publisher.close()
        line = view.publisher.describe()
    if sinks is not None:
        sinks.close()
    return line
