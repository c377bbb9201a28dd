"""Fixtures of the fault-injection suite; each stops what it started in a ``finally``."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from ._faults import ScriptedRobot, ServeSim


@pytest.fixture
def scripted_robot() -> Iterator[Callable[..., ScriptedRobot]]:
    started: list[ScriptedRobot] = []

    def start(behaviour: Any = None, **kw: Any) -> ScriptedRobot:
        robot = ScriptedRobot(behaviour, **kw)
        started.append(robot)
        return robot

    try:
        yield start
    finally:
        for robot in started:
            robot.stop()


@pytest.fixture
def serve_sim(tmp_path: Path) -> Iterator[Callable[..., ServeSim]]:
    started: list[ServeSim] = []

    def start(**kw: Any) -> ServeSim:
        server = ServeSim(tmp_path, **kw)
        started.append(server)
        return server.start()

    try:
        yield start
    finally:
        for server in started:
            server.stop()
