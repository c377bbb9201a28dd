"""Helpers of the fault-injection suite: misbehaving robots and learners, runs of the
real commands as subprocesses, small or read-only file systems, log inspection.

Everything here binds 127.0.0.1 only; the fixtures in ``conftest.py`` stop every
server and process they start.
"""

from __future__ import annotations

import json
import shlex
import shutil
import sqlite3
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import zmq

from qorl.realtime.protocol import Act, Hello, decode_request, encode
from qorl.realtime.robot_server import EnvRobot
from qorl.realtime.sim_process import SimRobotProcess, free_loopback_port

PYTHON = sys.executable

#: ``(request body, correct reply body) -> frames to send`` (``[]``: stay silent).
Behaviour = Callable[[dict[str, Any], dict[str, Any]], list[bytes]]
#: ``request body -> frames to send instead of consulting the robot at all``, or None.
Intercept = Callable[[dict[str, Any]], list[bytes] | None]


free_port = free_loopback_port


def wait_for(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def frozen_lake() -> Any:
    """16 states, 4 actions, deterministic: short episodes, easy to check by hand."""
    return gymnasium.make("FrozenLake-v1", is_slippery=False)


def frame(body: dict[str, Any]) -> bytes:
    return json.dumps(body, separators=(",", ":")).encode()


def needs_reset(request: dict[str, Any]) -> list[bytes]:
    """The robot's answer to an act when it has no episode (it did not move)."""
    error = {"code": "needs_reset", "message": "no episode in progress; send reset"}
    return [frame({"v": 1, "type": "error", "seq": request["seq"], **error})]


def nested(depth: int, **fields: Any) -> bytes:
    """A frame whose extra field ``x`` nests ``depth`` arrays (a JSON bomb)."""
    head = frame(fields)[:-1]
    return head + b',"x":' + b"[" * depth + b"]" * depth + b"}"


class ScriptedRobot:
    """A robot speaking the protocol correctly (an :class:`EnvRobot` over FrozenLake,
    answering at once), whose every reply passes through ``behaviour`` first, which
    may change, repeat, delay or drop it. ``intercept`` may answer a request before
    the robot sees it (it then does not move). ``requests`` records what the learner
    sent."""

    def __init__(
        self,
        behaviour: Behaviour | None = None,
        *,
        intercept: Intercept | None = None,
        env: Any = None,
        address: str | None = None,
    ) -> None:
        self.address = address or f"tcp://127.0.0.1:{free_port()}"
        self.core = EnvRobot(frozen_lake() if env is None else env, seed=0, action_time=0.01)
        self.behaviour = behaviour
        self.intercept = intercept
        self.requests: list[dict[str, Any]] = []
        #: (step, action, obs, reward) of every act the robot executed (not answered
        #: from its cache)
        self.executed: list[tuple[int, int, int, float]] = []
        self.sock: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.ROUTER)
        self.sock.setsockopt(zmq.LINGER, 0)
        end = time.monotonic() + 10
        while True:  # a robot restarting on its address: the old socket may linger briefly
            try:
                self.sock.bind(self.address)
                break
            except zmq.ZMQError:
                if time.monotonic() > end:
                    raise
                time.sleep(0.05)
        self._stop = False
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def correct_reply(self, raw: bytes) -> dict[str, Any]:
        request = decode_request(raw)
        try:
            if isinstance(request, Hello):
                message: Any = self.core.welcome(request.seq)
            elif isinstance(request, Act):
                new = self.core.check_act(request.step, request.action, request.run) is None
                message = self.core.act(request.seq, request.step, request.action, request.run)
                if new:
                    self.executed.append(
                        (request.step, request.action, message.obs, message.reward)
                    )
            else:
                message = self.core.reset(request.seq, request.seed)
        except Exception as exc:  # a refusal of the core robot (needs_reset, ...)
            code = getattr(exc, "code", "internal")
            return {"v": 1, "type": "error", "seq": request.seq, "code": code, "message": str(exc)}
        body: dict[str, Any] = json.loads(encode(message))
        return body

    def _loop(self) -> None:
        while not self._stop:
            if not self.sock.poll(20):
                continue
            ident, raw = self.sock.recv_multipart()[:2]
            body = json.loads(raw)
            self.requests.append(body)
            frames = None if self.intercept is None else self.intercept(body)
            if frames is None:
                reply = self.correct_reply(raw)
                frames = [frame(reply)] if self.behaviour is None else self.behaviour(body, reply)
            for out in frames:
                self.sock.send_multipart([ident, out])

    def count(self, kind: str) -> int:
        return sum(1 for r in self.requests if r.get("type") == kind)

    def stop(self) -> None:
        self._stop = True
        self.thread.join(timeout=5)
        self.sock.close()


class ServeSim(SimRobotProcess):
    """``qorl robot serve-sim`` as a child process on a free loopback port, tracing
    every request into ``tmp`` and writing its stderr beside the trace."""

    def __init__(
        self,
        tmp: Path,
        *,
        env: str = "FrozenLake-v1",
        time_scale: float = 100.0,
        keys: Path | None = None,
    ) -> None:
        port = free_loopback_port()
        trace = tmp / f"trace-{port}.jsonl"
        super().__init__(
            f"tcp://127.0.0.1:{port}",
            env=env,
            time_scale=time_scale,
            seed=0,
            trace=trace,
            stderr=trace.with_suffix(".stderr"),
            keys=keys,
        )

    def traced(self) -> list[dict[str, Any]]:
        if not self.trace.exists():
            return []
        return [json.loads(line) for line in self.trace.read_text().splitlines() if line]


def learn_cmd(address: str, log: Path, interactions: int, *extra: str) -> list[str]:
    """``qorl learn`` against ``address`` with short timeouts (a FrozenLake robot)."""
    return [
        PYTHON, "-m", "qorl", "learn",
        "--robot", address,
        "--log", str(log),
        "--interactions", str(interactions),
        "--method", "ps+de",
        "--progress", "none",
        "--timeout", "0.3",
        "--retries", "2",
        "--checkpoint-every", "10",
        *extra,
    ]  # fmt: skip


def in_process(cmd: Sequence[str], capsys: Any) -> subprocess.CompletedProcess[str]:
    """Run a ``learn_cmd``-style command line through ``qorl.cli.main`` in this process
    (no interpreter start-up: fast). An exception escaping ``main`` fails the test, as
    a traceback would reach a user of the command."""
    from qorl.cli import main

    argv = list(cmd)
    assert argv[:3] == [PYTHON, "-m", "qorl"], argv
    capsys.readouterr()
    rc = main(argv[3:])
    out = capsys.readouterr()
    return subprocess.CompletedProcess(argv, rc, out.out, out.err)


def run(cmd: Sequence[str], timeout: float = 60, **kw: Any) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(cmd), capture_output=True, text=True, timeout=timeout, **kw)


def assert_clear_error(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Exit code 2, no traceback, and the last line one error naming every needle."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    lines = proc.stderr.strip().splitlines()
    assert lines, "no error message"
    last = lines[-1]
    assert ": error: " in last, proc.stderr[-3000:]
    for needle in needles:
        assert needle in last, (needle, last)
    return last


def rows(log_dir: Path) -> list[tuple[Any, ...]]:
    """``(step, s, a, r, s2, terminated, truncated)`` of the completed rows, read-only."""
    db = sqlite3.connect(f"file:{log_dir / 'experience.sqlite'}?mode=ro", uri=True)
    try:
        return db.execute(
            "SELECT step, s, a, r, s2, terminated, truncated FROM steps "
            "WHERE r IS NOT NULL ORDER BY step"
        ).fetchall()
    finally:
        db.close()


def integrity(log_dir: Path) -> str:
    db = sqlite3.connect(f"file:{log_dir / 'experience.sqlite'}?mode=ro", uri=True)
    try:
        return str(db.execute("PRAGMA integrity_check").fetchone()[0])
    finally:
        db.close()


def as_trace(log_rows: list[tuple[Any, ...]]) -> list[tuple[Any, ...]]:
    return [(k, a, s2, r, bool(t), bool(u)) for k, _s, a, r, s2, t, u in log_rows]


def trace_tuples(entries: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    return [
        (t["step"], t["action"], t["obs"], t["reward"], t["terminated"], t["truncated"])
        for t in entries
    ]


# ------------------------------------------------------------------ file systems
def _unshare() -> str | None:
    return shutil.which("unshare")


def mounts_available() -> bool:
    """Whether this process may mount a private tmpfs (a mount namespace, as root)."""
    tool = _unshare()
    if tool is None:
        return False
    probe = subprocess.run(
        [tool, "--mount", "--propagation", "private", "sh", "-c",
         "d=$(mktemp -d) && mount -t tmpfs -o size=64k tmpfs \"$d\" && umount \"$d\"; "
         "s=$?; rmdir \"$d\"; exit $s"],
        capture_output=True,
    )  # fmt: skip
    return probe.returncode == 0


def in_mount_namespace(
    setup: str, cmd: Sequence[str], *, after: str = "", timeout: float = 60, **kw: Any
) -> subprocess.CompletedProcess[str]:
    """Run ``cmd`` after the shell commands ``setup``, then ``after``, in a private
    mount namespace: mounts made there vanish with the process, whatever happens
    (``after`` can copy files out of them). Returns ``cmd``'s exit code."""
    tool = _unshare()
    assert tool is not None
    script = f"{setup} && {{ {shlex.join(cmd)}; rc=$?; {after or ':'}; exit $rc; }}"
    return run([tool, "--mount", "--propagation", "private", "sh", "-c", script], timeout, **kw)


def read_only(path: Path) -> str:
    """Setup commands making ``path`` (a directory) a read-only bind mount of itself."""
    p = shlex.quote(str(path))
    return f"mount --bind {p} {p} && mount -o remount,bind,ro {p}"


def small_fs(path: Path, kib: int) -> str:
    """Setup commands mounting a ``kib`` KiB tmpfs on ``path`` (an empty directory)."""
    return f"mount -t tmpfs -o size={kib}k tmpfs {shlex.quote(str(path))}"
