"""Helpers of the real-time tests: free loopback ports, servers in threads and processes.

Every server started here binds 127.0.0.1 only; the fixtures in conftest.py stop them.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import gymnasium
import zmq

from qorl.agents.base import Agent
from qorl.loop.steps import Callback, StepMetrics, Transition
from qorl.realtime.experience_log import Experience
from qorl.realtime.robot_server import RobotServer
from qorl.realtime.sim_process import SimRobotProcess, free_loopback_port

PYTHON = sys.executable


free_port = free_loopback_port


class StepCollector(Callback):
    """Keeps the step metrics of every interaction the learner reports."""

    def __init__(self, each: Callable[[StepMetrics], None] | None = None) -> None:
        self.metrics: list[StepMetrics] = []
        self.each = each

    def on_step(self, agent: Agent, transition: Transition) -> bool | None:
        assert transition.metrics is not None
        if self.each is None:
            self.metrics.append(transition.metrics)
        else:
            self.each(transition.metrics)
        return None


def frozen_lake() -> Any:
    """A deterministic 16-state env whose transitions are easy to compute by hand."""
    return gymnasium.make("FrozenLake-v1", is_slippery=False)


class ThreadServer:
    """A RobotServer running in a background thread of the test process."""

    def __init__(
        self, env: Any, *, time_scale: float = 40.0, seed: int = 0, trace: TextIO | None = None
    ) -> None:
        self.address = f"tcp://127.0.0.1:{free_port()}"
        self.server = RobotServer(
            self.address, env=env, time_scale=time_scale, seed=seed, trace=trace
        )
        self._stop = False
        self.thread = threading.Thread(
            target=self.server.serve, kwargs={"should_stop": lambda: self._stop}, daemon=True
        )
        self.thread.start()

    def stop(self) -> None:
        self._stop = True
        self.thread.join(timeout=5)
        self.server.close()


class FakeRobot:
    """A raw ROUTER answering each request with the frames ``reply(request_frame)`` returns."""

    def __init__(self, reply: Callable[[bytes], list[bytes]]) -> None:
        self.address = f"tcp://127.0.0.1:{free_port()}"
        self.sock: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.ROUTER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.bind(self.address)
        self.reply = reply
        self.received: list[bytes] = []
        self._stop = False
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        while not self._stop:
            if self.sock.poll(20):
                ident, frame = self.sock.recv_multipart()
                self.received.append(frame)
                for answer in self.reply(frame):
                    self.sock.send_multipart([ident, answer])

    def stop(self) -> None:
        self._stop = True
        self.thread.join(timeout=5)
        self.sock.close()


class ServerProcess(SimRobotProcess):
    """``qorl robot serve-sim`` as a child process (CupFinder, time-scaled, quiet)."""

    def __init__(self, port: int, trace: Path, *, time_scale: float = 40.0, seed: int = 0) -> None:
        super().__init__(
            f"tcp://127.0.0.1:{port}",
            action_time=0.4,
            time_scale=time_scale,
            seed=seed,
            trace=trace,
            quiet=True,
            stderr=trace.with_suffix(".stderr"),
        )
        self.port = port


def learn_cmd(address: str, log: Path, interactions: int, *extra: str) -> list[str]:
    return [
        PYTHON,
        "-m",
        "qorl",
        "learn",
        "--robot",
        address,
        "--log",
        str(log),
        "--interactions",
        str(interactions),
        "--progress",
        "none",
        "--timeout",
        "1.0",
        "--retries",
        "8",
        *extra,
    ]


def wait_for(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def check_chained(rows: list[Experience], events: list[tuple[int | None, str, str]]) -> None:
    """Steps 0..n-1 once each; within an episode s2 -> next s; episodes change only at an end."""
    assert [e.step for e in rows] == list(range(len(rows)))
    restarts = {step for step, kind, _ in events if kind in ("void", "new-episode")}
    for prev, nxt in zip(rows, rows[1:], strict=False):
        if nxt.episode == prev.episode:
            assert prev.s2 == nxt.s, f"step {nxt.step} does not start where step {prev.step} ended"
            assert not (prev.terminated or prev.truncated)
        else:
            assert nxt.episode > prev.episode
            assert prev.terminated or prev.truncated or nxt.step in restarts
