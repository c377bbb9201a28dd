"""Fixtures of the real-time tests; each stops what it started in a ``finally``."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from ._realtime_helpers import FakeRobot, ServerProcess, ThreadServer, free_port, frozen_lake


@pytest.fixture
def thread_server() -> Iterator[Callable[..., ThreadServer]]:
    started: list[ThreadServer] = []

    def start(env: Any = None, **kw: Any) -> ThreadServer:
        srv = ThreadServer(frozen_lake() if env is None else env, **kw)
        started.append(srv)
        return srv

    try:
        yield start
    finally:
        for srv in started:
            srv.stop()


@pytest.fixture
def fake_robot() -> Iterator[Callable[[Callable[[bytes], list[bytes]]], FakeRobot]]:
    started: list[FakeRobot] = []

    def start(reply: Callable[[bytes], list[bytes]]) -> FakeRobot:
        robot = FakeRobot(reply)
        started.append(robot)
        return robot

    try:
        yield start
    finally:
        for robot in started:
            robot.stop()


@pytest.fixture
def server_process(tmp_path: Path) -> Iterator[Callable[..., ServerProcess]]:
    started: list[ServerProcess] = []

    def start(**kw: Any) -> ServerProcess:
        srv = ServerProcess(free_port(), tmp_path / f"trace-{len(started)}.jsonl", **kw)
        srv.start()
        started.append(srv)
        return srv

    try:
        yield start
    finally:
        for srv in started:
            srv.stop()
