"""Fixtures of the real-time tests; each stops what it started in a ``finally``."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from _started import stopped_at_the_end

from ._realtime_helpers import FakeRobot, ServerProcess, ThreadServer, free_port, frozen_lake


@pytest.fixture
def thread_server() -> Iterator[Callable[..., ThreadServer]]:
    def make(env: Any = None, **kw: Any) -> ThreadServer:
        return ThreadServer(frozen_lake() if env is None else env, **kw)

    with stopped_at_the_end(make) as start:
        yield start


@pytest.fixture
def fake_robot() -> Iterator[Callable[[Callable[[bytes], list[bytes]]], FakeRobot]]:
    with stopped_at_the_end(FakeRobot) as start:
        yield start


@pytest.fixture
def server_process(tmp_path: Path) -> Iterator[Callable[..., ServerProcess]]:
    made = 0

    def make(**kw: Any) -> ServerProcess:
        nonlocal made
        made += 1
        srv = ServerProcess(free_port(), tmp_path / f"trace-{made - 1}.jsonl", **kw)
        srv.start()
        return srv

    with stopped_at_the_end(make) as start:
        yield start
