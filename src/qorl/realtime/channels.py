"""The channels of a run as Foxglove sees it: topics, JSON schemas and the messages.

One definition serves both the live view (``qorl learn --foxglove`` / ``--mcap``,
:mod:`qorl.realtime.live_view`) and the export of a finished log (``qorl log export
--format mcap``, :mod:`qorl.realtime.log_export`), so a panel or a script written
against one reads the other. Every channel is JSON-encoded with a JSON schema (its
``title`` is the schema name). This module is pure: dictionaries in and out, no
Foxglove import.

Channels (``*``: the live view only; the log does not hold it):

``/qorl/run``
    The run's settings, once: the log's ``meta`` (method, settings, the agent's full
    config, seed, sizes, robot) and the run id.
``/qorl/step``
    One message per completed interaction, the experience log's row exactly:
    ``step, episode, s, a, r, s2, terminated, truncated, boot, robot_episode``.
``/qorl/episode``
    One message per finished episode: its length (interactions), return (sum of the
    robot's rewards), how it ended, and the trailing mean return of the last
    :data:`TRAILING_EPISODES` episodes. Derived from the steps by
    :class:`EpisodeTracker`, so the live view and the export give the same messages.
``/qorl/decision`` *
    The agent at the moment it chose the action of ``step`` in state ``s``: Q(s, .),
    the behaviour policy's probabilities over the actions (after the choice was
    recorded), directed exploration's bonus epsilon*sqrt(m/n) per action (null for
    strategies without one) and the greedy action.
``/qorl/timing`` *
    The real-time loop's metrics of ``step``: decision latency, backups and planning
    time while its action ran, idle-time utilisation, value updates since the previous
    step, delivery delay (milliseconds; null where not measured).
``/qorl/void``, ``/qorl/checkpoint``, ``/qorl/event``
    Voided intents, agent checkpoints and the log's notable events (the export; the
    live view publishes what happens during the run on ``/qorl/event`` only through
    the log).
``/qorl/readings`` *
    The robot's sensor readings as it reports them (plot data), when it sends them.
``/qorl/scene`` *
    A ``foxglove.SceneUpdate`` of the arena (robot, obstacles, cup) when the robot
    sends its scene (``qorl robot serve-sim --scene``).
``/qorl/camera`` *
    A ``foxglove.CompressedImage``: the robot's camera frame, when it sends one.

The last three come from the optional ``extras`` of the protocol's observation
(:mod:`qorl.realtime.extras`), stamped with the robot's clock when it sends one.
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Mapping
from typing import Any

#: How many finished episodes the trailing mean return of ``/qorl/episode`` covers.
TRAILING_EPISODES = 10

RUN = "/qorl/run"
STEP = "/qorl/step"
EPISODE = "/qorl/episode"
DECISION = "/qorl/decision"
TIMING = "/qorl/timing"
VOID = "/qorl/void"
CHECKPOINT = "/qorl/checkpoint"
EVENT = "/qorl/event"
READINGS = "/qorl/readings"
SCENE = "/qorl/scene"
CAMERA = "/qorl/camera"

_INT = {"type": "integer"}
_NUM = {"type": "number"}
_BOOL = {"type": "boolean"}
_STR = {"type": "string"}
_OPT_NUM = {"type": ["number", "null"]}
_OPT_INT = {"type": ["integer", "null"]}
_NUMS = {"type": "array", "items": _NUM}


def _schema(title: str, description: str, properties: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": dict(properties),
        "required": list(properties),
    }


#: The JSON schema of every JSON channel, by topic.
SCHEMAS: dict[str, dict[str, Any]] = {
    RUN: _schema(
        "qorl.Run",
        "The run's settings as its experience log records them",
        {"run": _STR, "method": _STR, "seed": _OPT_INT, "settings": {"type": "object"}},
    ),
    STEP: _schema(
        "qorl.Step",
        "One completed interaction (s, a, r, s2) of the experience log",
        {
            "step": _INT,
            "episode": _INT,
            "s": _INT,
            "a": _INT,
            "r": _NUM,
            "s2": _INT,
            "terminated": _BOOL,
            "truncated": _BOOL,
            "boot": _STR,
            "robot_episode": _INT,
        },
    ),
    EPISODE: _schema(
        "qorl.Episode",
        "A finished episode: length, return and the trailing mean return",
        {
            "episode": _INT,
            "first_step": _INT,
            "last_step": _INT,
            "length": _INT,
            "return": _NUM,
            "ended": {"type": "string", "enum": ["terminated", "truncated", "interrupted"]},
            "trailing_mean_return": _NUM,
            "trailing_episodes": _INT,
        },
    ),
    DECISION: _schema(
        "qorl.Decision",
        "The agent when it chose the action of a step: Q(s, .), probabilities, bonus",
        {
            "step": _INT,
            "s": _INT,
            "a": _INT,
            "q": _NUMS,
            "probabilities": {"type": ["array", "null"], "items": _NUM},
            "bonus": {"type": ["array", "null"], "items": _NUM},
            "greedy": _INT,
        },
    ),
    TIMING: _schema(
        "qorl.Timing",
        "The real-time loop's metrics of one interaction (milliseconds)",
        {
            "step": _INT,
            "episode": _INT,
            "latency_ms": _OPT_NUM,
            "backups": _INT,
            "planning_ms": _NUM,
            "action_ms": _NUM,
            "idle_used": _NUM,
            "updates": _INT,
            "updates_since_last": _INT,
            "delivery_ms": _OPT_NUM,
        },
    ),
    VOID: _schema(
        "qorl.Void",
        "A voided intent: an action chosen, never an experience",
        {"id": _INT, "step": _INT, "s": _INT, "a": _INT},
    ),
    CHECKPOINT: _schema(
        "qorl.Checkpoint",
        "An agent checkpoint holding the interactions before step",
        {
            "step": _INT,
            "path": _STR,
            "updates": _INT,
            "acted": _BOOL,
            "voids": _INT,
            "sha256": {"type": ["string", "null"]},
        },
    ),
    EVENT: _schema(
        "qorl.Event",
        "A notable event of the log (resume, void, robot restart, error)",
        {"step": _OPT_INT, "kind": _STR, "detail": _STR},
    ),
    READINGS: _schema(
        "qorl.Readings",
        "The robot's sensor readings with the observation of a step (reset: step null)",
        {"step": _OPT_INT, "readings": {"type": "object", "additionalProperties": _NUM}},
    ),
}

#: Every topic, in the order the sinks create them (JSON channels, then Foxglove's).
TOPICS: tuple[str, ...] = (*SCHEMAS, SCENE, CAMERA)


def _finite(value: float) -> float:
    """JSON has no NaN/inf: the log never holds them (rewards are checked), but a
    timing can be inf in a pathological case; publish null-free finite numbers."""
    return float(value) if math.isfinite(value) else 0.0


def run_message(meta: Mapping[str, Any]) -> dict[str, Any]:
    """``/qorl/run`` from the log's ``meta``."""
    seed = meta.get("seed")
    return {
        "run": str(meta.get("run", "")),
        "method": str(meta.get("method", "")),
        "seed": None if seed is None else int(seed),
        "settings": {k: v for k, v in meta.items() if k != "run"},
    }


def step_message(exp: Any) -> dict[str, Any]:
    """``/qorl/step`` from an :class:`~qorl.realtime.experience_log.Experience`."""
    return {
        "step": int(exp.step),
        "episode": int(exp.episode),
        "s": int(exp.s),
        "a": int(exp.a),
        "r": float(exp.r),
        "s2": int(exp.s2),
        "terminated": bool(exp.terminated),
        "truncated": bool(exp.truncated),
        "boot": str(exp.boot),
        "robot_episode": int(exp.robot_episode),
    }


def void_message(void: Any) -> dict[str, Any]:
    """``/qorl/void`` from a :class:`~qorl.realtime.experience_log.Void`."""
    return {"id": int(void.id), "step": int(void.step), "s": int(void.s), "a": int(void.a)}


def checkpoint_message(ckpt: Any) -> dict[str, Any]:
    """``/qorl/checkpoint`` from a :class:`~qorl.realtime.experience_log.Checkpoint`."""
    return {
        "step": int(ckpt.step),
        "path": f"{ckpt.path.parent.name}/{ckpt.path.name}",
        "updates": int(ckpt.updates),
        "acted": bool(ckpt.acted),
        "voids": int(ckpt.voids),
        "sha256": ckpt.sha256,
    }


def event_message(step: int | None, kind: str, detail: str) -> dict[str, Any]:
    """``/qorl/event`` from one of :meth:`ExperienceLog.events`'s tuples."""
    return {"step": None if step is None else int(step), "kind": str(kind), "detail": str(detail)}


def timing_message(metrics: Any, updates_since_last: int) -> dict[str, Any]:
    """``/qorl/timing`` from a :class:`~qorl.realtime.learner.StepMetrics`."""
    m = metrics
    return {
        "step": int(m.step),
        "episode": int(m.episode),
        "latency_ms": None if m.latency is None else _finite(1e3 * m.latency),
        "backups": int(m.backups),
        "planning_ms": _finite(1e3 * m.planning),
        "action_ms": _finite(1e3 * m.action),
        "idle_used": _finite(m.utilisation),
        "updates": int(m.updates),
        "updates_since_last": int(updates_since_last),
        "delivery_ms": None if m.delivery is None else _finite(1e3 * m.delivery),
    }


def decision_message(
    step: int,
    s: int,
    a: int,
    q: Any,
    probabilities: Any | None,
    bonus: Any | None,
) -> dict[str, Any]:
    """``/qorl/decision``: ``q``, ``probabilities`` and ``bonus`` are rows over the actions."""
    q_row = [_finite(v) for v in q]
    best = max(range(len(q_row)), key=lambda k: (q_row[k], -k))  # ties: lowest index
    return {
        "step": int(step),
        "s": int(s),
        "a": int(a),
        "q": q_row,
        "probabilities": None if probabilities is None else [_finite(v) for v in probabilities],
        "bonus": None if bonus is None else [_finite(v) for v in bonus],
        "greedy": int(best),
    }


class EpisodeTracker:
    """Turn the stream of ``/qorl/step`` messages into ``/qorl/episode`` messages.

    An episode ends at a terminated or truncated step, or -- ``"interrupted"`` -- when
    a step of another (learner) episode arrives first (the robot restarted, an intent
    was voided). Its return is the sum of the robot's rewards ``r`` (untransformed,
    as logged); the trailing mean covers the last :data:`TRAILING_EPISODES` finished
    episodes, this one included.
    """

    def __init__(self, trailing: int = TRAILING_EPISODES) -> None:
        self._returns: deque[float] = deque(maxlen=trailing)
        self._episode: int | None = None
        self._first = 0
        self._last = 0
        self._length = 0
        self._return = 0.0

    def add(self, step: Mapping[str, Any]) -> list[dict[str, Any]]:
        """The episode messages that ``step`` completes (zero, one or two)."""
        done: list[dict[str, Any]] = []
        if self._episode is not None and step["episode"] != self._episode and self._length:
            done.append(self._finish("interrupted"))
        if self._length == 0:
            self._episode, self._first, self._return = int(step["episode"]), int(step["step"]), 0.0
        self._length += 1
        self._last = int(step["step"])
        self._return += float(step["r"])
        if step["terminated"] or step["truncated"]:
            done.append(self._finish("terminated" if step["terminated"] else "truncated"))
        return done

    def _finish(self, ended: str) -> dict[str, Any]:
        self._returns.append(self._return)
        message = {
            "episode": int(self._episode if self._episode is not None else -1),
            "first_step": self._first,
            "last_step": self._last,
            "length": self._length,
            "return": self._return,
            "ended": ended,
            "trailing_mean_return": sum(self._returns) / len(self._returns),
            "trailing_episodes": len(self._returns),
        }
        self._length = 0
        self._episode = None
        return message


def encode(message: Mapping[str, Any]) -> bytes:
    """A channel message as the JSON bytes every sink writes (compact, UTF-8)."""
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode("utf-8")
