"""``RemoteRobot``: a robot in another process, reached over ZeroMQ (DEALER -> ROUTER).

The client keeps at most one request outstanding. Each request has a fresh ``seq``;
replies with another ``seq`` (late answers to a request already retried, duplicates)
are counted in ``ignored`` and dropped -- they can never be mistaken for the current
answer. If no answer arrives within the request's patience (for ``act``: the robot's
action time plus ``timeout``; otherwise ``timeout``) the *same* frame is sent again,
up to ``retries`` times; the robot answers a retry from its cache (same client and
seq) or, for ``act``, by its idempotency key ``step``, so a retry never moves the
robot twice. When all retries are used up, :class:`~qorl.realtime.robot.RobotTimeout`
names the address, the request and the time waited.

ZeroMQ reconnects by itself when the robot process restarts on the same address;
the new robot answers the retried ``act`` with ``needs_reset``
(:class:`~qorl.realtime.robot.RobotNeedsReset`), and its new ``boot`` id is counted
in ``restarts``. An observation of an ``act`` under another ``boot`` than the one the
episode began with contradicts that rule (a restarted robot has no episode), so it is
not used: :class:`~qorl.realtime.robot.RobotBootChanged`.

A reply that cannot be used -- not decodable, over the size or nesting limits, or
with a value outside the documented limits (``docs/protocol.md``) -- is dropped and
announced through ``notify``; the request is then re-sent after a backoff (0.1 s,
doubling, at most the request's patience), and when all retries are used up,
:class:`RobotProtocolError` names the last problem. A robot never crashes the client,
and an unusable one ends it after a bounded time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zmq
from zmq.utils.monitor import recv_monitor_message

from qorl.realtime.protocol import (
    Act,
    CodedError,
    Error,
    Hello,
    Observation,
    ProtocolError,
    Request,
    Reset,
    Welcome,
    decode_reply,
    encode,
)
from qorl.realtime.robot import (
    Robot,
    RobotBootChanged,
    RobotError,
    RobotNeedsReset,
    RobotRefused,
    RobotTimeout,
    StepResult,
)
from qorl.realtime.transport import LearnerKeys, open_socket, require_keys_off_loopback

_SCHEMES = ("tcp://", "ipc://", "inproc://")
#: Socket events of a failed security handshake (libzmq >= 4.3).
_HANDSHAKE_FAILED = (
    zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL
    | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL
    | zmq.EVENT_HANDSHAKE_FAILED_AUTH
)
#: First wait before re-sending a request whose reply was unusable (s); doubles.
_BAD_REPLY_BACKOFF = 0.1
#: Most frames read in one receive call (a flood of late replies cannot starve the
#: retry clock).
_MAX_FRAMES_PER_RECEIVE = 100


class RobotProtocolError(CodedError, RobotError, ValueError):
    """The robot sent a message that violates the protocol (``code`` says how)."""


@dataclass
class _Outstanding:
    request: Request
    frame: bytes
    first_sent: float
    next_retry: float
    patience: float
    boot: str | None
    attempts: int = 1
    bad: int = 0
    last_bad: str = ""
    last_bad_code: str = ""
    announced: int = 0  # the last attempt whose bad reply was announced


def validate_address(address: str) -> str:
    """Return ``address`` if it is a ZeroMQ endpoint this client can connect to."""
    if not isinstance(address, str) or not address.startswith(_SCHEMES):
        raise ValueError(f"robot address must look like tcp://HOST:PORT, got {address!r}")
    if address.startswith("tcp://"):
        host, _, port = address[len("tcp://") :].rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"robot address must look like tcp://HOST:PORT, got {address!r}")
    return address


class RemoteRobot(Robot):
    """A robot behind the qorl wire protocol (see ``docs/protocol.md``).

    The constructor connects and performs the ``hello`` handshake (so a robot that does
    not answer, or speaks another protocol version, fails here with a clear error).

    Args:
        address: ZeroMQ endpoint of the robot, e.g. ``tcp://127.0.0.1:5555``.
        timeout: seconds to wait for an answer beyond the action time, per attempt.
        retries: how many times a request is re-sent before giving up.
        notify: receives a one-line notice for every re-sent request (None: silent;
            the count is in ``resent`` either way).
        reset_timeout: seconds to wait for the answer to a ``reset``, per attempt (None:
            ``timeout``). A real robot may answer a reset only once an operator has
            placed it (``examples/robot_template.py``), which can take minutes.
        keys: the learner's CURVE keys and the robot's public key
            (:func:`~qorl.realtime.transport.load_learner_keys`): the link is then
            encrypted and only the holder of the robot's secret key is talked to.
            None: an open link, refused on any but a loopback address.
    """

    def __init__(
        self,
        address: str,
        *,
        timeout: float = 2.0,
        retries: int = 5,
        context: zmq.Context[Any] | None = None,
        notify: Callable[[str], None] | None = None,
        reset_timeout: float | None = None,
        keys: LearnerKeys | None = None,
    ) -> None:
        self.address = validate_address(address)
        require_keys_off_loopback(self.address, keys, "robot address")
        if not (isinstance(timeout, (int, float)) and timeout > 0):
            raise ValueError(f"timeout must be a number > 0, got {timeout!r}")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ValueError(f"retries must be an int >= 0, got {retries!r}")
        if reset_timeout is not None and not (
            isinstance(reset_timeout, (int, float)) and reset_timeout > 0
        ):
            raise ValueError(f"reset_timeout must be None or a number > 0, got {reset_timeout!r}")
        self.timeout = float(timeout)
        self.reset_timeout = self.timeout if reset_timeout is None else float(reset_timeout)
        self.retries = retries
        self._notify = notify
        self._ctx = context or zmq.Context.instance()
        self.keys = keys
        self._sock = open_socket(self._ctx, zmq.DEALER, address, bind=False, learner_keys=keys)
        self._monitor: zmq.Socket[Any] | None = None
        if keys is not None:  # to tell a refused handshake from a robot that is not there
            self._monitor = self._sock.get_monitor_socket(_HANDSHAKE_FAILED)
        self._seq = 0
        self._out: _Outstanding | None = None
        self.ignored = 0
        self.resent = 0
        self.restarts = 0
        self.bad_replies = 0
        self.boot: str | None = None
        self.n_observations = 0
        self.n_actions = 0
        self.action_time = 0.0
        try:
            welcome = self.status()
        except BaseException:
            self.close()
            raise
        self.robot_name = welcome.robot
        self.n_observations = welcome.n_observations
        self.n_actions = welcome.n_actions
        self.action_time = welcome.action_time

    # ----------------------------------------------------------------- requests
    @property
    def pending(self) -> bool:
        return self._out is not None

    def _start(self, request: Request, patience: float) -> None:
        if self._out is not None:
            raise RobotError(
                f"robot {self.address}: a request is still outstanding "
                f"({self._out.request.type} seq {self._out.request.seq})"
            )
        frame = encode(request)
        self._send(frame)
        now = time.perf_counter()
        self._out = _Outstanding(request, frame, now, now + patience, patience, self.boot)

    def _send(self, frame: bytes) -> None:
        """Send without ever blocking: while ZeroMQ has no connection to the robot (it
        dropped one, e.g. after an oversized frame, and is reconnecting) the frame is
        not sent, and the request's retry clock sends it again."""
        try:
            self._sock.send(frame, zmq.NOBLOCK)
        except zmq.Again:
            pass

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def status(self) -> Welcome:
        """The hello handshake: the robot's description and current state."""
        self._start(Hello(seq=self._next_seq(), client="qorl-learner"), self.timeout)
        reply: Welcome = self._wait_reply(None)  # _finish checked that it is a Welcome
        return reply

    def start_reset(self, seed: int | None = None) -> None:
        self._start(Reset(seq=self._next_seq(), seed=seed), self.reset_timeout)

    def send_action(self, step: int, action: int) -> None:
        if not 0 <= action < self.n_actions:
            raise ValueError(f"action {action} is outside 0..{self.n_actions - 1}")
        self._start(
            Act(seq=self._next_seq(), step=step, action=action, run=self.run_id),
            self.action_time + self.timeout,
        )

    # ----------------------------------------------------------------- replies
    @staticmethod
    def _what(out: _Outstanding) -> str:
        req = out.request
        return f"act step {req.step} (action {req.action})" if isinstance(req, Act) else req.type

    def _describe(self, out: _Outstanding) -> str:
        return f"robot {self.address} did not answer {self._what(out)}"

    def _receive(self, wait_s: float) -> Any:
        """Return the reply to the outstanding request if it arrives within wait_s."""
        out = self._out
        assert out is not None
        if wait_s > 0 and not self._sock.poll(max(1, int(wait_s * 1000)), zmq.POLLIN):
            return None
        for _ in range(_MAX_FRAMES_PER_RECEIVE):
            try:
                frame = self._sock.recv(zmq.NOBLOCK)
            except zmq.Again:
                return None
            try:
                reply = decode_reply(frame, n_observations=self.n_observations or None)
            except ProtocolError as exc:
                self._drop_bad(out, exc.code, str(exc))
                continue
            if reply.seq != out.request.seq and not (
                isinstance(reply, Error) and reply.seq is None
            ):
                self.ignored += 1
                continue
            # an error with seq null answers a request the robot could not read: with at
            # most one request outstanding it is this one (never dropped as "late")
            return reply
        return None

    def _drop_bad(self, out: _Outstanding, code: str, problem: str) -> None:
        """Drop an unusable reply, say so, and re-send the request after a backoff."""
        out.bad += 1
        out.last_bad, out.last_bad_code = problem, code
        self.bad_replies += 1
        backoff = min(out.patience, _BAD_REPLY_BACKOFF * 2 ** (out.attempts - 1))
        out.next_retry = min(out.next_retry, time.perf_counter() + backoff)
        if self._notify is not None and out.announced < out.attempts:  # one line per attempt
            out.announced = out.attempts
            self._notify(
                f"robot {self.address} sent a bad message for {self._what(out)}: {problem}; dropped"
            )

    def _wait_reply(self, timeout: float | None) -> Any:
        end = None if timeout is None else time.perf_counter() + timeout
        while True:
            out = self._out
            assert out is not None
            now = time.perf_counter()
            limit = out.next_retry if end is None else min(out.next_retry, end)
            reply = self._receive(max(0.0, limit - now))
            if reply is not None:
                return self._finish(reply)
            now = time.perf_counter()
            if now >= out.next_retry:
                if out.attempts > self.retries:
                    self._out = None
                    if out.bad:
                        raise RobotProtocolError(
                            out.last_bad_code,
                            f"robot {self.address} sent a bad message for {self._what(out)} "
                            f"({out.bad} bad in {out.attempts} attempts, "
                            f"{now - out.first_sent:.1f} s): {out.last_bad}",
                        )
                    raise RobotTimeout(
                        f"{self._describe(out)} after {out.attempts} attempts "
                        f"({now - out.first_sent:.1f} s); {self._why_silent()}"
                    )
                self._send(out.frame)  # same frame, same seq: idempotent retry
                out.attempts += 1
                self.resent += 1
                if self._notify is not None and out.bad == 0:
                    self._notify(
                        f"{self._describe(out)} within {out.patience:.1f} s; re-sending "
                        f"(attempt {out.attempts} of {self.retries + 1})"
                    )
                out.next_retry = now + out.patience
            if end is not None and now >= end:
                return None

    def _finish(self, reply: Any) -> Any:
        out = self._out
        assert out is not None
        self._out = None
        if isinstance(reply, Error):
            message = (
                f"robot {self.address} refused {out.request.type} seq {out.request.seq}: "
                f"[{reply.code}] {reply.message}"
            )
            if reply.code == "needs_reset":
                raise RobotNeedsReset(message)
            if reply.code in ("malformed", "bad_version", "bad_type"):
                raise RobotProtocolError(reply.code, message)
            raise RobotRefused(reply.code, message)
        boot = reply.boot
        if self.boot is not None and boot != self.boot:
            self.restarts += 1
        self.boot = boot
        if isinstance(out.request, Act) and out.boot is not None and boot != out.boot:
            raise RobotBootChanged(
                f"robot {self.address} answered act step {out.request.step} as boot {boot}, "
                f"but the episode began under boot {out.boot} (a restarted robot has no "
                "episode and must answer needs_reset); the observation is not used"
            )
        if isinstance(out.request, Hello):
            if not isinstance(reply, Welcome):
                raise RobotProtocolError(
                    "bad_type", f"robot {self.address} answered hello with {reply.type!r}"
                )
            return reply
        if not isinstance(reply, Observation):
            raise RobotProtocolError(
                "bad_type", f"robot {self.address} answered {out.request.type} with {reply.type!r}"
            )
        expected = out.request.step if isinstance(out.request, Act) else None
        if reply.step != expected:
            raise RobotProtocolError(
                "malformed", f"robot {self.address} answered step {expected} with step {reply.step}"
            )
        return reply

    def poll(self, timeout: float = 0.0) -> StepResult | None:
        if self._out is None:
            raise RobotError("poll() without an outstanding request")
        reply = self._wait_reply(max(0.0, timeout))
        return None if reply is None else StepResult.of(reply, robot_sent=reply.t_robot)

    def _why_silent(self) -> str:
        """What a timeout most likely means: with keys, a failed CURVE handshake (the
        robot does not list this learner's key, or the peer is not the robot of
        ``robot.key``) is told apart from a robot that is not there."""
        failed = False
        while self._monitor is not None and self._monitor.poll(0):
            event = recv_monitor_message(self._monitor)
            failed = failed or bool(event["event"] & _HANDSHAKE_FAILED)
        if failed:
            return (
                "the CURVE handshake failed: the robot does not allow this learner's key, or "
                "the peer at that address is not the robot of robot.key (copy the keys made "
                "by 'qorl robot keys' again)"
            )
        return "is it running at that address?"

    def close(self) -> None:
        if self._monitor is not None:
            self._sock.disable_monitor()
            self._monitor.close()
        self._sock.close()
