"""The qorl robot wire protocol, version 1: small JSON frames with strict validation.

A learner (client) and a robot (server) exchange one UTF-8 JSON object per ZeroMQ
frame. Every message carries

* ``v``    -- the protocol version (:data:`PROTOCOL_VERSION`); a peer speaking another
  version is refused with an ``error`` of code ``bad_version``;
* ``type`` -- one of the request types ``hello``, ``reset``, ``act`` (learner ->
  robot) or the reply types ``welcome``, ``observation``, ``error`` (robot -> learner);
* ``seq``  -- the sender's message sequence number; a reply echoes the ``seq`` of its
  request, so a late or duplicated reply is recognised and ignored.

``act`` also carries ``step``, the learner's global interaction index: the robot's
idempotency key. A retried ``act`` with a step the robot already executed returns the
cached observation instead of moving twice. The full description with examples is in
``docs/protocol.md``.

This module is pure (bytes in, dataclasses out); the transport is
:mod:`qorl.realtime.zmq_robot` (client) and :mod:`qorl.realtime.robot_server` (server).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any, TypeAlias

from qorl.realtime.extras import check_extras

#: The protocol version this module speaks. Bump on any incompatible change.
PROTOCOL_VERSION = 1

#: Error codes a robot may send (``error.code``), see ``docs/protocol.md``.
ERROR_CODES: tuple[str, ...] = (
    "malformed",  # not JSON / not an object / missing or mistyped field
    "bad_version",  # ``v`` is not PROTOCOL_VERSION
    "bad_type",  # unknown ``type``
    "bad_action",  # action outside 0..n_actions-1
    "needs_reset",  # no episode in progress (fresh robot, or the episode ended)
    "stale_step",  # act.step older than the last executed step
    "step_conflict",  # act.step equals the last executed step but with another action
    "busy",  # another act/reset is still being executed
    "internal",  # the robot failed while executing
    "obs_out_of_range",  # (learner side) an observation outside the robot's space
    "out_of_range",  # (learner side) a size, time or reward outside the documented limits
    "too_many_peers",  # the robot serves as many clients as it may (a new one must wait)
    "rate_limited",  # this client sent more requests per second than the robot serves
)

# ------------------------------------------------------------------------------ limits
# Everything a peer says is checked against these before it is used (docs/protocol.md,
# "Limits"). A frame is bounded before it is parsed: its size, then its nesting depth.

#: Longest frame either side parses (bytes). The transport drops frames above
#: :data:`MAX_TRANSPORT_BYTES` unread; frames in between are refused as ``malformed``.
MAX_FRAME_BYTES = 65536
#: Longest frame the ZeroMQ sockets accept at all (``ZMQ_MAXMSGSIZE``); a peer sending
#: more is disconnected by ZeroMQ before anything is allocated for the frame.
MAX_TRANSPORT_BYTES = 1 << 20
#: Deepest nesting of JSON arrays and objects in a frame (a protocol message is one
#: flat object, depth 1; unknown extra fields may nest a little).
MAX_NESTING = 32
#: Largest integer field (steps, sequence numbers, episodes): SQLite's INTEGER range.
MAX_INT = 2**63 - 1
#: Largest observation space a robot may announce in ``welcome``.
MAX_OBSERVATIONS = 10_000_000
#: Largest action space a robot may announce in ``welcome``.
MAX_ACTIONS = 10_000
#: Largest ``n_observations * n_actions`` (a tabular agent of this size takes ~0.4 GB).
MAX_PAIRS = 10_000_000
#: Longest ``action_time`` a robot may announce (seconds); it must also be > 0.
MAX_ACTION_TIME = 60.0
#: Largest ``|reward|`` a robot may report. Far tighter than the agents' own bound
#: (:data:`qorl._validation.MAX_ABS_REWARD`): a robot's reward of more than a million
#: is taken for a fault of the robot, not a reward to learn from.
MAX_ROBOT_REWARD = 1e6


class CodedError(Exception):
    """An error that carries a protocol error ``code`` (one of :data:`ERROR_CODES`)."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


class ProtocolError(CodedError, ValueError):
    """A message that violates the protocol; ``code`` is one of :data:`ERROR_CODES`."""


# ----------------------------------------------------------------------------- requests
@dataclass(frozen=True)
class Hello:
    """Learner -> robot: open (or re-open) the link; answered by :class:`Welcome`."""

    seq: int
    client: str = "qorl"
    type: str = "hello"


@dataclass(frozen=True)
class Reset:
    """Learner -> robot: start a new episode; answered by :class:`Observation` (step None)."""

    seq: int
    seed: int | None = None
    type: str = "reset"


@dataclass(frozen=True)
class Act:
    """Learner -> robot: execute ``action`` as interaction number ``step`` of run ``run``.

    Answered by an :class:`Observation` once the motion is done (about 0.4 s on the
    paper's robot). ``(run, step)`` is the idempotency key: re-sending the same
    ``(run, step, action)`` never moves the robot twice. ``run`` is the learner's run
    id (stable across its restarts); a new run starts its steps afresh.
    """

    seq: int
    step: int
    action: int
    run: str = ""
    type: str = "act"


# ------------------------------------------------------------------------------ replies
@dataclass(frozen=True)
class Welcome:
    """Robot -> learner: reply to :class:`Hello`, describing the robot and its state.

    ``boot`` is a random id chosen when the robot process starts: a change tells the
    learner the robot restarted. ``last_run`` / ``last_step`` identify the last executed
    act (None if none since boot), ``episode`` the robot's current episode index (None before the
    first reset), ``episode_active`` whether acts are accepted now, and ``obs`` the
    current observation (None if no episode has started since boot).
    """

    seq: int
    robot: str
    boot: str
    n_observations: int
    n_actions: int
    action_time: float
    last_run: str | None
    last_step: int | None
    episode: int | None
    episode_active: bool
    obs: int | None
    type: str = "welcome"


@dataclass(frozen=True)
class Observation:
    """Robot -> learner: the result of an :class:`Act` (``step`` set) or a :class:`Reset`.

    ``t_robot`` is the robot's ``time.perf_counter()`` when the reply was sent (only
    comparable with the learner's clock on the same host: Linux CLOCK_MONOTONIC).
    ``extras``: optional readings, scene and camera frame for people to look at, never
    learned from (:mod:`qorl.realtime.extras`; left out of the frame when None).
    """

    seq: int
    boot: str
    step: int | None
    obs: int
    reward: float
    terminated: bool
    truncated: bool
    episode: int
    t_robot: float | None = None
    type: str = "observation"
    extras: dict[str, Any] | None = None


@dataclass(frozen=True)
class Error:
    """Robot -> learner: the request ``seq`` (None if unreadable) was refused."""

    seq: int | None
    code: str
    message: str
    type: str = "error"


Request: TypeAlias = Hello | Reset | Act
Reply: TypeAlias = Welcome | Observation | Error
Message: TypeAlias = Request | Reply

_REQUESTS: dict[str, type[Request]] = {"hello": Hello, "reset": Reset, "act": Act}
_REPLIES: dict[str, type[Reply]] = {"welcome": Welcome, "observation": Observation, "error": Error}


def encode(message: Message) -> bytes:
    """Serialise ``message`` to one UTF-8 JSON frame (``v``, ``type`` first; compact)."""
    fields = dict(message.__dict__)  # flat dataclasses: cheaper than asdict's deep copy
    body: dict[str, Any] = {"v": PROTOCOL_VERSION, "type": fields.pop("type")}
    if fields.get("extras", 0) is None:  # optional field: absent unless sent
        del fields["extras"]
    body.update(fields)
    return json.dumps(body, separators=(",", ":"), allow_nan=False).encode("utf-8")


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name} is not allowed")


_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')
_NOT_BRACKETS = bytes(sorted(set(range(256)) - set(b"[]{}")))
_SEQ = re.compile(rb'"seq"\s*:\s*(\d{1,19})(?![\d.eE])')


def nesting_depth(raw: bytes) -> int:
    """The deepest nesting of JSON arrays and objects in ``raw`` (brackets inside
    strings do not count); linear in the length, without parsing."""
    brackets = _JSON_STRING.sub(b'""', raw).translate(None, _NOT_BRACKETS)
    depth = deepest = 0
    for ch in brackets:
        if ch in b"[{":
            depth += 1
            deepest = max(deepest, depth)
        else:
            depth -= 1
    return deepest


def check_frame(frame: object) -> bytes:
    """``frame`` as bytes if its size and nesting are within the limits, else
    :class:`ProtocolError` (``malformed``). Nothing is parsed before this passes."""
    if not isinstance(frame, (bytes, bytearray, memoryview)):
        raise ProtocolError("malformed", f"frame must be bytes, got {type(frame).__name__}")
    raw = bytes(frame)
    if len(raw) > MAX_FRAME_BYTES:
        raise ProtocolError(
            "malformed", f"frame of {len(raw)} bytes exceeds the limit of {MAX_FRAME_BYTES}"
        )
    # cheap test first: a frame with few brackets cannot nest deeply
    if raw.count(b"[") + raw.count(b"{") > MAX_NESTING:
        depth = nesting_depth(raw)
        if depth > MAX_NESTING:
            raise ProtocolError(
                "malformed", f"frame nests {depth} levels deep (the limit is {MAX_NESTING})"
            )
    return raw


def _parse(frame: bytes) -> dict[str, Any]:
    raw = check_frame(frame)
    try:
        body = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        preview = raw[:60].decode("utf-8", errors="replace")
        raise ProtocolError("malformed", f"not a JSON message ({exc}): {preview!r}") from None
    if not isinstance(body, dict):
        raise ProtocolError(
            "malformed", f"message must be a JSON object, got {type(body).__name__}"
        )
    if "v" not in body:
        raise ProtocolError("malformed", "message has no protocol version field 'v'")
    version = body["v"]
    if version != PROTOCOL_VERSION or isinstance(version, bool):
        raise ProtocolError(
            "bad_version",
            f"protocol version {version!r} is not supported (this side speaks v{PROTOCOL_VERSION})",
        )
    return body


def guess_seq(frame: bytes) -> int | None:
    """The ``seq`` of a frame that could not be decoded, read from its first bytes
    only (never parses the frame); None if there is none."""
    match = _SEQ.search(bytes(frame[:256]))
    if match is None:
        return None
    value = int(match.group(1))
    return value if value <= MAX_INT else None


def _int(
    body: dict[str, Any],
    key: str,
    kind: str,
    *,
    optional: bool = False,
    minimum: int = 0,
    maximum: int = MAX_INT,
) -> Any:
    if key not in body:
        if optional:
            return None
        raise ProtocolError("malformed", f"{kind} message lacks field {key!r}")
    value = body[key]
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProtocolError("malformed", f"{kind}.{key} must be an integer, got {value!r}")
    if value < minimum:
        raise ProtocolError("malformed", f"{kind}.{key} must be >= {minimum}, got {value!r}")
    if value > maximum:
        code = "malformed" if maximum == MAX_INT else "out_of_range"
        raise ProtocolError(code, f"{kind}.{key} must be <= {maximum}, got {value!r}")
    return value


def _bool(body: dict[str, Any], key: str, kind: str) -> bool:
    value = body.get(key)
    if not isinstance(value, bool):
        raise ProtocolError("malformed", f"{kind}.{key} must be true or false, got {value!r}")
    return value


def _float(body: dict[str, Any], key: str, kind: str, *, optional: bool = False) -> Any:
    if key not in body or body[key] is None:
        if optional:
            return None
        raise ProtocolError("malformed", f"{kind} message lacks field {key!r}")
    value = body[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ProtocolError("malformed", f"{kind}.{key} must be a finite number, got {value!r}")
    return float(value)


def _str(body: dict[str, Any], key: str, kind: str) -> str:
    value = body.get(key)
    if not isinstance(value, str):
        raise ProtocolError("malformed", f"{kind}.{key} must be a string, got {value!r}")
    return value


def _optional_str(body: dict[str, Any], key: str, kind: str) -> str | None:
    value = body.get(key)
    if value is not None and not isinstance(value, str):
        raise ProtocolError("malformed", f"{kind}.{key} must be a string or null, got {value!r}")
    return value


def _type(body: dict[str, Any], allowed: dict[str, Any], side: str) -> str:
    kind = body.get("type")
    if not isinstance(kind, str) or kind not in allowed:
        raise ProtocolError(
            "bad_type", f"unknown {side} message type {kind!r} (expected one of {sorted(allowed)})"
        )
    return kind


def decode_request(frame: bytes) -> Request:
    """Parse and validate a learner -> robot frame; raise :class:`ProtocolError`.

    Range checks that need the robot's sizes (the action) are the robot's job.
    """
    body = _parse(frame)
    kind = _type(body, _REQUESTS, "request")
    seq = _int(body, "seq", kind)
    if kind == "hello":
        client = body.get("client", "qorl")
        if not isinstance(client, str):
            raise ProtocolError("malformed", f"hello.client must be a string, got {client!r}")
        return Hello(seq=seq, client=client)
    if kind == "reset":
        return Reset(seq=seq, seed=_int(body, "seed", kind, optional=True))
    run = body.get("run", "")
    if not isinstance(run, str):
        raise ProtocolError("malformed", f"act.run must be a string, got {run!r}")
    return Act(seq=seq, step=_int(body, "step", kind), action=_int(body, "action", kind), run=run)


def decode_reply(frame: bytes, *, n_observations: int | None = None) -> Reply:
    """Parse and validate a robot -> learner frame; raise :class:`ProtocolError`.

    With ``n_observations`` given, an observation outside ``0..n_observations-1`` is
    refused (code ``obs_out_of_range``).
    """
    body = _parse(frame)
    kind = _type(body, _REPLIES, "reply")
    if kind == "error":
        return Error(
            seq=_int(body, "seq", kind, optional=True),
            code=_str(body, "code", kind),
            message=_str(body, "message", kind),
        )
    seq = _int(body, "seq", kind)
    if kind == "welcome":
        welcome = Welcome(
            seq=seq,
            robot=_str(body, "robot", kind),
            boot=_str(body, "boot", kind),
            n_observations=_int(body, "n_observations", kind, minimum=1, maximum=MAX_OBSERVATIONS),
            n_actions=_int(body, "n_actions", kind, minimum=1, maximum=MAX_ACTIONS),
            action_time=_float(body, "action_time", kind),
            last_run=_optional_str(body, "last_run", kind),
            last_step=_int(body, "last_step", kind, optional=True),
            episode=_int(body, "episode", kind, optional=True),
            episode_active=_bool(body, "episode_active", kind),
            obs=_int(body, "obs", kind, optional=True),
        )
        if welcome.n_observations * welcome.n_actions > MAX_PAIRS:
            raise ProtocolError(
                "out_of_range",
                f"welcome announces {welcome.n_observations} observations x "
                f"{welcome.n_actions} actions, more than the limit of {MAX_PAIRS} pairs",
            )
        if not 0 < welcome.action_time <= MAX_ACTION_TIME:
            raise ProtocolError(
                "out_of_range",
                f"welcome.action_time must be in (0, {MAX_ACTION_TIME:g}] seconds, "
                f"got {welcome.action_time!r}",
            )
        if welcome.obs is not None and welcome.obs >= welcome.n_observations:
            raise ProtocolError(
                "obs_out_of_range",
                f"welcome.obs {welcome.obs} is outside 0..{welcome.n_observations - 1}",
            )
        return welcome
    obs = _int(body, "obs", kind, minimum=-(2**62))
    if obs < 0 or (n_observations is not None and obs >= n_observations):
        upper = "?" if n_observations is None else str(n_observations - 1)
        raise ProtocolError(
            "obs_out_of_range", f"observation {obs} is outside the observation space 0..{upper}"
        )
    reward = _float(body, "reward", kind)
    if not abs(reward) <= MAX_ROBOT_REWARD:
        raise ProtocolError(
            "out_of_range",
            f"observation.reward {reward!r} is outside "
            f"[-{MAX_ROBOT_REWARD:g}, {MAX_ROBOT_REWARD:g}]",
        )
    return Observation(
        seq=seq,
        boot=_str(body, "boot", kind),
        step=_int(body, "step", kind, optional=True),
        obs=obs,
        reward=reward,
        terminated=_bool(body, "terminated", kind),
        truncated=_bool(body, "truncated", kind),
        episode=_int(body, "episode", kind),
        t_robot=_float(body, "t_robot", kind, optional=True),
        extras=_extras(body.get("extras")),
    )


def _extras(value: Any) -> dict[str, Any] | None:
    try:
        return check_extras(value)
    except ValueError as exc:
        raise ProtocolError("malformed", str(exc)) from None
