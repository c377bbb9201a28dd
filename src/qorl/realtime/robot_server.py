"""The robot's side of the link: ``EnvRobot`` (command semantics) and ``RobotServer``.

:class:`EnvRobot` drives a discrete Gymnasium env by protocol commands, with no
timing. :class:`RobotServer` serves it over ZeroMQ: it is ``qorl robot serve-sim``
(CupFinder, or any discrete env) and the server of a real robot
(``examples/robot_template.py``, whose env moves the hardware).

The server binds a ZeroMQ ROUTER socket and answers the protocol's requests (see
``docs/protocol.md``). It acts only on command: nothing moves without an ``act``.
Each action takes ``action_time / time_scale`` seconds of wall time before its
observation is sent (the env step itself is computed at once; the reply waits), and
meanwhile the server stays responsive: ``hello`` is answered at once, a retried
``act`` of the step in progress is attached to the pending reply, anything else gets
``busy``. A retried request (same client identity and ``seq``) is answered from a
cache; a retried ``act`` from a *new* client (a learner that restarted) is recognised
by its ``step`` and answered with the cached observation (never executed twice).

Who may talk to it: with ``keys`` (:func:`qorl.realtime.transport.load_robot_keys`)
only learners whose public key is listed complete the CURVE handshake; without keys
the server binds only a loopback address (:mod:`qorl.realtime.transport`). At most
``max_peers`` clients are served at a time (a client silent for
:data:`PEER_IDLE` seconds no longer counts), each at most ``max_rate`` requests per
second; a client over either limit gets one ``too_many_peers`` / ``rate_limited``
error a second and a logged line, the rest of its requests are dropped unread.

The server never dies of a message: a frame is bounded (size, nesting) before it is
parsed, and any failure while handling one becomes an ``error`` reply (``malformed``
for a bad frame, ``internal`` for anything else) and a logged line.
"""

from __future__ import annotations

import json
import secrets
import sys
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

import zmq
from zmq.auth.thread import ThreadAuthenticator

from qorl.realtime.extras import cupfinder_extras
from qorl.realtime.protocol import (
    MAX_ACTION_TIME,
    Act,
    Error,
    Hello,
    Observation,
    ProtocolError,
    Reset,
    Welcome,
    decode_request,
    encode,
    guess_seq,
)
from qorl.realtime.transport import RobotKeys, open_socket, require_keys_off_loopback

_CACHE_SIZE = 64
#: Most requests handled between two checks of the pending reply's due time.
_MAX_PER_ROUND = 100
#: Most error lines logged per 10 s.
_ERRORS_PER_WINDOW = 20
#: Most clients served at a time (a learner, a monitor, a restarted learner whose old
#: connection has not timed out yet, ...).
MAX_PEERS = 16
#: Seconds after which a silent client no longer counts against :data:`MAX_PEERS`.
PEER_IDLE = 5.0
#: Most ``too_many_peers`` / ``rate_limited`` replies per second, to all clients.
_REFUSALS_PER_SECOND = 10


class EnvRobot:
    """A Gymnasium env with discrete spaces, driven by protocol commands (no timing).

    The command semantics shared by :class:`SimulatedRobot` and the ``serve-sim``
    server: ``reset`` starts an episode (the first reset uses ``seed``, later ones
    continue the env's own generator unless a seed is given); ``act(step, action)``
    executes only when ``step`` is newer than the last executed step and an episode
    is active; the same step again returns the cached result (idempotent retry).
    Refusals raise :class:`~qorl.realtime.protocol.ProtocolError` with the code.

    Args:
        env: the environment (``Discrete`` observation and action spaces).
        seed: seed of the first reset (None: fresh entropy).
        name: the robot's name reported in ``welcome``.
        action_time: nominal wall time of one action, reported in ``welcome``.
    """

    def __init__(
        self,
        env: Any,
        *,
        seed: int | None = None,
        name: str = "cupfinder-sim",
        action_time: float = 0.4,
    ) -> None:
        n_obs = getattr(env.observation_space, "n", None)
        n_act = getattr(env.action_space, "n", None)
        if n_obs is None or n_act is None:
            raise ValueError(
                f"env must have Discrete observation and action spaces, got "
                f"{env.observation_space!r} and {env.action_space!r}"
            )
        if seed is not None and (not isinstance(seed, int) or seed < 0):
            raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")
        self.env = env
        self.name = name
        self.n_observations = int(n_obs)
        self.n_actions = int(n_act)
        self.action_time = float(action_time)
        self.boot = secrets.token_hex(8)
        self._first_seed = seed
        self._reset_count = 0
        self.episode = -1
        self.episode_active = False
        self.obs: int | None = None
        self.last_step: int | None = None
        self.last_run: str | None = None
        self._last_action: int | None = None
        self._last_result: Observation | None = None

    def welcome(self, seq: int) -> Welcome:
        return Welcome(
            seq=seq,
            robot=self.name,
            boot=self.boot,
            n_observations=self.n_observations,
            n_actions=self.n_actions,
            action_time=self.action_time,
            last_run=self.last_run,
            last_step=self.last_step,
            episode=None if self.episode < 0 else self.episode,
            episode_active=self.episode_active,
            obs=self.obs,
        )

    def reset(self, seq: int, seed: int | None = None) -> Observation:
        if seed is None and self._reset_count == 0:
            seed = self._first_seed
        obs, _info = self.env.reset(seed=seed)
        self._reset_count += 1
        self.episode += 1
        self.episode_active = True
        self.obs = int(obs)
        return Observation(
            seq=seq,
            boot=self.boot,
            step=None,
            obs=self.obs,
            reward=0.0,
            terminated=False,
            truncated=False,
            episode=self.episode,
        )

    def check_act(self, step: int, action: int, run: str = "") -> Observation | None:
        """Return the cached result if ``(run, step)`` was already executed, None if it may run.

        Raises ProtocolError if the act is refused. Steps are compared only within one
        run: the first act of another run is never stale.
        """
        if not 0 <= action < self.n_actions:
            raise ProtocolError("bad_action", f"action {action} is outside 0..{self.n_actions - 1}")
        same_run = run == self.last_run
        if same_run and self.last_step is not None and step == self.last_step:
            if action != self._last_action:
                raise ProtocolError(
                    "step_conflict",
                    f"step {step} was executed with action {self._last_action}, not {action}",
                )
            return self._last_result
        if same_run and self.last_step is not None and step < self.last_step:
            raise ProtocolError(
                "stale_step", f"step {step} is older than the last executed step {self.last_step}"
            )
        if not self.episode_active:
            raise ProtocolError(
                "needs_reset",
                f"no episode in progress (robot boot {self.boot}, last step "
                f"{self.last_step}); send reset",
            )
        return None

    def act(self, seq: int, step: int, action: int, run: str = "") -> Observation:
        """Execute (or replay) interaction ``step`` of ``run``; see :meth:`check_act`."""
        cached = self.check_act(step, action, run)
        if cached is not None:
            return Observation(**{**cached.__dict__, "seq": seq})
        obs, reward, terminated, truncated, _info = self.env.step(action)
        self.obs = int(obs)
        self.last_step = step
        self.last_run = run
        self._last_action = action
        if terminated or truncated:
            self.episode_active = False
        self._last_result = Observation(
            seq=seq,
            boot=self.boot,
            step=step,
            obs=self.obs,
            reward=float(reward),
            terminated=bool(terminated),
            truncated=bool(truncated),
            episode=self.episode,
        )
        return self._last_result


def make_cupfinder(env_id: str = "qorl/CupFinder-v0") -> Any:
    """Create the CupFinder environment (or another registered discrete env)."""
    import gymnasium

    import qorl.envs  # noqa: F401 - registers qorl/CupFinder-v0

    return gymnasium.make(env_id)


@dataclass
class _PendingAct:
    run: str
    step: int
    action: int
    due: float
    result: Observation
    recipients: list[tuple[bytes, int]] = field(default_factory=list)


class RobotServer:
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
        keys: the robot's CURVE keys and allowed learners
            (:func:`~qorl.realtime.transport.load_robot_keys`); None: an open link,
            refused on any but a loopback address.
        max_peers: most clients served at a time (default :data:`MAX_PEERS`).
        max_rate: most requests per second of one client (burst: one second's worth);
            None: ``max(100, 20 / seconds per action)``, twenty times what a learner
            needs.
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
        keys: RobotKeys | None = None,
        max_peers: int = 0,
        max_rate: float | None = None,
        scene: bool = False,
        camera: bool = False,
    ) -> None:
        if not isinstance(bind, str) or "://" not in bind:
            raise ValueError(f"bind address must look like tcp://HOST:PORT, got {bind!r}")
        require_keys_off_loopback(bind, keys, "robot bind address")
        max_peers = max_peers or MAX_PEERS
        if isinstance(max_peers, bool) or not isinstance(max_peers, int) or max_peers < 1:
            raise ValueError(f"max_peers must be an int >= 1, got {max_peers!r}")
        if max_rate is not None and not (
            isinstance(max_rate, (int, float)) and 0 < max_rate < float("inf")
        ):
            raise ValueError(f"max_rate must be None or a number > 0, got {max_rate!r}")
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
        self.keys = keys
        self.max_peers = max_peers
        self.max_rate = (
            max(100.0, 20.0 / (self.delay or self.robot.action_time))
            if max_rate is None
            else float(max_rate)
        )
        self._scene, self._camera = bool(scene), bool(camera)
        self._log = log
        self._trace = trace
        self._auth: Any = None
        if keys is None:
            self._ctx = context or zmq.Context.instance()
        else:
            # the authenticator serves every socket of its context: a keyed server has
            # its own context, so another server of this process keeps its own policy
            self._ctx = zmq.Context()
            self._auth = ThreadAuthenticator(self._ctx)
            self._auth.start()
            self._auth.configure_curve(domain="*", location=str(keys.allowed))
        try:
            self._sock = open_socket(self._ctx, zmq.ROUTER, bind, bind=True, robot_keys=keys)
        except BaseException:
            self._stop_auth()
            raise
        #: identity -> [tokens, last request (monotonic), last refusal sent]; oldest first
        self._peers: OrderedDict[bytes, list[float]] = OrderedDict()
        #: clients refused for lack of room: identity -> [_, _, last refusal sent]
        self._waiting: OrderedDict[bytes, list[float]] = OrderedDict()
        self._refusal_window: list[float] = [0.0, 0]  # start, refusals sent in it
        self.refused_peers = 0
        self.rate_limited = 0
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

    def _admit(self, identity: bytes) -> bool:
        """Whether to read a request of ``identity`` (within the peer and rate limits);
        if not, at most one refusal a second per peer and ten in all are sent."""
        now = time.monotonic()
        peer = self._peers.get(identity)
        if peer is None:
            while self._peers:  # forget peers silent for PEER_IDLE seconds
                oldest = next(iter(self._peers.values()))
                if now - oldest[1] < PEER_IDLE:
                    break
                self._peers.popitem(last=False)
            if len(self._peers) >= self.max_peers:
                self.refused_peers += 1
                waiting = self._waiting.pop(identity, [0.0, 0.0, 0.0])
                self._waiting[identity] = waiting  # newest last; the oldest are forgotten
                while len(self._waiting) > _CACHE_SIZE:
                    self._waiting.popitem(last=False)
                self._refuse(
                    identity,
                    waiting,
                    "too_many_peers",
                    f"{len(self._peers)} clients are active (the limit is {self.max_peers}); "
                    f"a new one is served when one has been silent for {PEER_IDLE:g} s",
                )
                return False
            peer = self._peers[identity] = [self.max_rate, now, 0.0]
        peer[0] = min(self.max_rate, peer[0] + (now - peer[1]) * self.max_rate)
        peer[1] = now
        self._peers.move_to_end(identity)
        if peer[0] < 1.0:
            self.rate_limited += 1
            self._refuse(
                identity,
                peer,
                "rate_limited",
                f"more than {self.max_rate:g} requests per second from one client; "
                "requests dropped",
            )
            return False
        peer[0] -= 1.0
        return True

    def _refuse(self, identity: bytes, peer: list[float], code: str, message: str) -> None:
        now = time.monotonic()
        if now - peer[2] < 1.0:
            return
        peer[2] = now
        if now - self._refusal_window[0] >= 1.0:
            self._refusal_window = [now, 0]
        if self._refusal_window[1] >= _REFUSALS_PER_SECOND:
            return
        self._refusal_window[1] += 1
        self._error(identity, None, code, message, cache=False)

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
            f"serving {self.robot.name} on {self.bind} "
            f"({'CURVE, allowed keys in ' + str(self.keys.allowed) if self.keys else 'open'}, "
            f"boot {self.robot.boot}, "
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
                    if not self._admit(parts[0]):
                        continue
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

    def _stop_auth(self) -> None:
        if self._auth is not None:
            self._auth.stop()
            self._auth = None
            self._ctx.term()

    def close(self) -> None:
        self._sock.close()
        self._stop_auth()
        self.robot.env.close()


def main_print(text: str) -> None:
    """Log function for the CLI: one flushed line on stderr."""
    print(f"[serve-sim {time.strftime('%H:%M:%S')}] {text}", file=sys.stderr, flush=True)
