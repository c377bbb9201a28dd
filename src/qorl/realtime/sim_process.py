"""The simulated robot in a child process: ``qorl robot serve-sim`` on a loopback address.

What a test, a benchmark or a user's script needs to put the simulated robot in
another process, as a real robot is: a free loopback address, the command line, start,
stop (SIGTERM, then SIGKILL after a timeout) and kill (SIGKILL, as a crash)::

    with SimRobotProcess(free_loopback_address(), time_scale=40.0) as robot:
        ...  # qorl learn --robot robot.address ...

The child's stderr goes to a file when ``stderr`` is a path (a pipe nobody reads could
fill up and block it; :meth:`SimRobotProcess.stop` returns what it wrote), to this
process's stderr with ``stderr="inherit"``, else nowhere.
"""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path
from typing import Literal, Self


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


def free_loopback_address() -> str:
    """``tcp://127.0.0.1:PORT`` for a :func:`free_loopback_port`."""
    return f"tcp://127.0.0.1:{free_loopback_port()}"


class SimRobotProcess:
    """``qorl robot serve-sim`` as a child process (see ``qorl robot serve-sim --help``).

    Parameters
    ----------
    address:
        Where it binds, e.g. from :func:`free_loopback_address`.
    env:
        ``--env`` (a Gymnasium id); None: CupFinder.
    action_time, time_scale, seed:
        ``--action-time`` (None: the command's default), ``--time-scale``, ``--seed``.
    trace:
        ``--trace`` file (every request and reply), or None.
    quiet:
        ``--quiet``.
    stderr:
        A file for the child's stderr, ``"inherit"`` (this process's), or None
        (discarded).
    keys:
        ``--keys`` (the robot's key folder of ``qorl robot keys``), or None (open).
    """

    def __init__(
        self,
        address: str,
        *,
        env: str | None = None,
        action_time: float | None = None,
        time_scale: float = 1.0,
        seed: int = 0,
        trace: Path | None = None,
        quiet: bool = False,
        stderr: Path | Literal["inherit"] | None = None,
        keys: Path | None = None,
    ) -> None:
        self.address = address
        self.trace = trace
        self.stderr = stderr
        self.command = [sys.executable, "-m", "qorl", "robot", "serve-sim", "--bind", address]
        if env is not None:
            self.command += ["--env", env]
        if action_time is not None:
            self.command += ["--action-time", str(action_time)]
        self.command += ["--time-scale", str(time_scale), "--seed", str(seed)]
        if trace is not None:
            self.command += ["--trace", str(trace)]
        if keys is not None:
            self.command += ["--keys", str(keys)]
        if quiet:
            self.command.append("--quiet")
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> Self:
        """Start the child (it binds and serves on its own; clients retry until it does)."""
        if self.stderr is None or self.stderr == "inherit":
            target = subprocess.DEVNULL if self.stderr is None else None
            self.proc = subprocess.Popen(self.command, stdout=subprocess.DEVNULL, stderr=target)
        else:
            with open(self.stderr, "wb") as err:
                self.proc = subprocess.Popen(self.command, stdout=subprocess.DEVNULL, stderr=err)
        return self

    def alive(self) -> bool:
        """True while the child runs."""
        return self.proc is not None and self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL (a crash), and wait for it."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)

    def stop(self, timeout: float = 10.0) -> str:
        """SIGTERM, SIGKILL if it has not ended after ``timeout`` s (idempotent); its
        stderr ("" when discarded)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        if not isinstance(self.stderr, Path) or not self.stderr.exists():
            return ""
        return self.stderr.read_text(encoding="utf-8", errors="replace")

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()
