"""``qorl robot serve-sim``: CupFinder served as a robot over the wire protocol, in real time.

The server binds a ZeroMQ ROUTER socket and answers the protocol's requests (see
``docs/protocol.md``). It acts only on command: nothing moves without an ``act``.
Each action takes ``action_time / time_scale`` seconds of wall time before its
observation is sent (the env step itself is computed at once; the reply waits), and
meanwhile the server stays responsive: ``hello`` is answered at once, a retried
``act`` of the step in progress is attached to the pending reply, anything else gets
``busy``. A retried request (same client identity and ``seq``) is answered from a
cache; a retried ``act`` from a *new* client (a learner that restarted) is recognised
by its ``step`` and answered with the cached observation (never executed twice).

The server never dies of a message: a frame is bounded (size, nesting) before it is
parsed, and any failure while handling one becomes an ``error`` reply (``malformed``
for a bad frame, ``internal`` for anything else) and a logged line.
"""

from __future__ import annotations

import json
import sys
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

import zmq

from qorl.realtime.extras import cupfinder_extras
from qorl.realtime.protocol import (
    MAX_ACTION_TIME,
    MAX_TRANSPORT_BYTES,
    Act,
    Error,
    Hello,
    Observation,
    ProtocolError,
    Reset,
    decode_request,
    encode,
    guess_seq,
)
from qorl.realtime.robot import EnvRobot, make_cupfinder

_CACHE_SIZE = 64
#: Most requests handled between two checks of the pending reply's due time.
_MAX_PER_ROUND = 100
#: Most error lines logged per 10 s.
_ERRORS_PER_WINDOW = 20


@dataclass
class _PendingAct:
    run: str
    step: int
    action: int
    due: float
    result: Observation
    recipients: list[tuple[bytes, int]] = field(default_factory=list)


class SimServer:
    """Serve a discrete Gymnasium env (default CupFinder) as a real-time robot.

    Args:
        bind: ZeroMQ endpoint to bind, e.g. ``tcp://127.0.0.1:5555``.
        env: env instance or registered id.
        action_time: nominal seconds per action (paper: about 0.4).
        time_scale: divides ``action_time`` (wall time per action = action_time / time_scale).
        seed: seed of the first reset (later resets continue the env's generator).
        log: where to print one line per event (None: silent).
        trace: optional text stream receiving one JSON line per observation sent for
            an executed act (``step, action, obs, reward, terminated, truncated,
            episode``) -- the robot's own record, to audit the learner's log.
        simulate_delay: hold each observation back for the action time (simulation).
            A real robot whose ``env.step`` itself takes the motion's time passes
            False: ``action_time`` is then only reported to the learner.
        name: the robot's name in ``welcome``.
        scene: send the optional ``extras`` with each observation: CupFinder's scene
            and readings, for the live view (:mod:`qorl.realtime.extras`).
        camera: with ``scene``, also the robot's camera frame (JPEG) in ``extras``.
    """

    def __init__(
        self,
        bind: str,
        *,
        env: Any = "qorl/CupFinder-v0",
        action_time: float = 0.4,
        time_scale: float = 1.0,
        seed: int | None = None,
        log: Callable[[str], None] | None = None,
        trace: TextIO | None = None,
        simulate_delay: bool = True,
        name: str = "cupfinder-sim",
        context: zmq.Context[Any] | None = None,
        scene: bool = False,
        camera: bool = False,
    ) -> None:
        if not isinstance(bind, str) or "://" not in bind:
            raise ValueError(f"bind address must look like tcp://HOST:PORT, got {bind!r}")
        if not (isinstance(action_time, (int, float)) and 0 < action_time <= MAX_ACTION_TIME):
            raise ValueError(
                f"action_time must be in (0, {MAX_ACTION_TIME:g}] seconds (the protocol's "
                f"limit), got {action_time!r}"
            )
        if not (isinstance(time_scale, (int, float)) and 0 < time_scale < float("inf")):
            raise ValueError(f"time_scale must be a number > 0, got {time_scale!r}")
        if isinstance(env, str):
            env = make_cupfinder(env)
        self.delay = float(action_time) / float(time_scale)
        self.robot = EnvRobot(env, seed=seed, action_time=self.delay, name=name)
        if not simulate_delay:
            self.delay = 0.0
        self.bind = bind
        self._scene, self._camera = bool(scene), bool(camera)
        self._log = log
        self._trace = trace
        self._ctx = context or zmq.Context.instance()
        self._sock = self._ctx.socket(zmq.ROUTER)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.MAXMSGSIZE, MAX_TRANSPORT_BYTES)
        try:
            self._sock.bind(bind)
        except zmq.ZMQError as exc:
            self._sock.close()
            raise ValueError(f"cannot bind robot server to {bind!r}: {exc}") from None
        self._cache: OrderedDict[bytes, tuple[int, bytes]] = OrderedDict()
        self._pending: _PendingAct | None = None
        self.handled = 0
        self.executed = 0
        self.failed = 0
        self._window: list[float] = [time.monotonic(), 0, 0]  # start, shown, suppressed

    # ------------------------------------------------------------------ messaging
    def _say(self, text: str) -> None:
        if self._log is not None:
            self._log(text)

    def _say_error(self, text: str) -> None:
        """Log an error line, at most :data:`_ERRORS_PER_WINDOW` per 10 s (a client
        flooding bad frames cannot flood the log)."""
        now = time.monotonic()
        if now - self._window[0] > 10.0:
            if self._window[2]:
                self._say(f"{self._window[2]} more errors in the last 10 s not shown")
            self._window = [now, 0, 0]
        if self._window[1] < _ERRORS_PER_WINDOW:
            self._window[1] += 1
            self._say(text)
        else:
            self._window[2] += 1

    def _send(self, identity: bytes, seq: int | None, frame: bytes, *, cache: bool = True) -> None:
        self._sock.send_multipart([identity, frame])
        if seq is not None and cache:
            self._cache[identity] = (seq, frame)
            self._cache.move_to_end(identity)
            while len(self._cache) > _CACHE_SIZE:
                self._cache.popitem(last=False)

    def _reply_observation(self, identity: bytes, seq: int, obs: Observation) -> None:
        stamped = Observation(**{**obs.__dict__, "seq": seq, "t_robot": time.perf_counter()})
        self._send(identity, seq, encode(stamped))

    def _error(
        self, identity: bytes, seq: int | None, code: str, message: str, *, cache: bool = True
    ) -> None:
        self._say_error(f"error {code}: {message}")
        frame = encode(Error(seq=seq, code=code, message=message))
        self._send(identity, seq, frame, cache=cache)

    def _handle(self, identity: bytes, frame: bytes) -> None:
        self.handled += 1
        try:
            self._dispatch(identity, frame)
        except Exception as exc:  # never die of a message: answer it, log it, keep serving
            self.failed += 1
            message = f"handling a request failed: {type(exc).__name__}: {exc}"
            try:
                self._error(identity, guess_seq(frame), "internal", message, cache=False)
            except Exception as send_exc:  # the reply cannot be sent either: a logged drop
                self._say(f"{message}; the error reply was dropped ({send_exc})")

    def _dispatch(self, identity: bytes, frame: bytes) -> None:
        try:
            request = decode_request(frame)
        except ProtocolError as exc:
            # not cached: the seq was only guessed, the request never understood
            self._error(identity, guess_seq(frame), exc.code, str(exc), cache=False)
            return
        cached = self._cache.get(identity)
        if cached is not None and cached[0] == request.seq:
            self._sock.send_multipart([identity, cached[1]])  # retried request: same answer
            return
        if isinstance(request, Hello):
            self._send(identity, request.seq, encode(self.robot.welcome(request.seq)))
            return
        pending = self._pending
        if isinstance(request, Reset):
            if pending is not None:
                self._error(
                    identity, request.seq, "busy", f"step {pending.step} is still executing"
                )
                return
            obs = self._with_extras(self.robot.reset(request.seq, request.seed))
            self._say(f"reset: episode {obs.episode}, obs {obs.obs}")
            self._reply_observation(identity, request.seq, obs)
            return
        assert isinstance(request, Act)
        if pending is not None:
            if (request.run, request.step, request.action) == (
                pending.run,
                pending.step,
                pending.action,
            ):
                if (identity, request.seq) not in pending.recipients:
                    pending.recipients.append((identity, request.seq))
                return
            self._error(identity, request.seq, "busy", f"step {pending.step} is still executing")
            return
        try:
            done = self.robot.check_act(request.step, request.action, request.run)
            if done is not None:
                self._reply_observation(identity, request.seq, done)
                return
            result = self._with_extras(
                self.robot.act(request.seq, request.step, request.action, request.run)
            )
        except ProtocolError as exc:
            self._error(identity, request.seq, exc.code, str(exc))
            return
        except Exception as exc:  # the env failed: report, keep serving
            self._error(identity, request.seq, "internal", f"{type(exc).__name__}: {exc}")
            return
        self.executed += 1
        self._pending = _PendingAct(
            run=request.run,
            step=request.step,
            action=request.action,
            due=time.perf_counter() + self.delay,
            result=result,
            recipients=[(identity, request.seq)],
        )

    def _with_extras(self, obs: Observation) -> Observation:
        """``obs`` with the env's scene in ``extras`` (when asked for, and CupFinder)."""
        if not self._scene:
            return obs
        extras = cupfinder_extras(self.robot.env, obs.obs, camera=self._camera, t=time.time())
        return obs if extras is None else Observation(**{**obs.__dict__, "extras": extras})

    def _flush_due(self) -> None:
        pending = self._pending
        if pending is None or time.perf_counter() < pending.due:
            return
        self._pending = None
        for identity, seq in pending.recipients:
            self._reply_observation(identity, seq, pending.result)
        if self._trace is not None:
            r = pending.result
            line = json.dumps(
                {
                    "run": pending.run,
                    "step": pending.step,
                    "action": pending.action,
                    "obs": r.obs,
                    "reward": r.reward,
                    "terminated": r.terminated,
                    "truncated": r.truncated,
                    "episode": r.episode,
                    "boot": r.boot,
                }
            )
            try:
                self._trace.write(line + "\n")
                self._trace.flush()
            except (OSError, ValueError) as exc:  # full disk, closed file: serve on, say so
                self._say(f"cannot write the trace any more ({exc}); tracing stopped")
                self._trace = None

    # ------------------------------------------------------------------ loop
    def serve(
        self, *, should_stop: Callable[[], bool] | None = None, max_seconds: float | None = None
    ) -> None:
        """Answer requests until ``should_stop()`` is true or ``max_seconds`` have passed."""
        end = None if max_seconds is None else time.perf_counter() + max_seconds
        timed_by_env = self.delay <= 0 and self.robot.action_time != 0
        self._say(
            f"serving {self.robot.name} on {self.bind} (boot {self.robot.boot}, "
            f"{self.robot.action_time:.4f} s per action"
            f"{', timed by the env itself' if timed_by_env else ''})"
        )
        while True:
            if should_stop is not None and should_stop():
                return
            now = time.perf_counter()
            if end is not None and now >= end:
                return
            wait = 0.1
            if self._pending is not None:
                wait = min(wait, max(0.0, self._pending.due - now))
            if self._sock.poll(int(wait * 1000) if wait > 0.001 else 0, zmq.POLLIN):
                for _ in range(_MAX_PER_ROUND):  # a flood cannot delay a due reply forever
                    try:
                        parts = self._sock.recv_multipart(zmq.NOBLOCK)
                    except zmq.Again:
                        break
                    if len(parts) != 2:
                        if parts:
                            self._error(
                                parts[0],
                                None,
                                "malformed",
                                f"expected one frame per message, got {len(parts) - 1}",
                            )
                        continue
                    self._handle(parts[0], parts[1])
            elif self._pending is not None:
                # sub-millisecond remainder: spin briefly so the reply leaves on time
                while time.perf_counter() < self._pending.due:
                    pass
            self._flush_due()

    def close(self) -> None:
        self._sock.close()
        self.robot.env.close()


def main_print(text: str) -> None:
    """Log function for the CLI: one flushed line on stderr."""
    print(f"[serve-sim {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)
