"""Fixtures of the fault-injection suite; each stops what it started in a ``finally``."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from _started import stopped_at_the_end

from ._faults import ScriptedRobot, ServeSim


@pytest.fixture
def scripted_robot() -> Iterator[Callable[..., ScriptedRobot]]:
    with stopped_at_the_end(ScriptedRobot) as start:
        yield start


@pytest.fixture
def serve_sim(tmp_path: Path) -> Iterator[Callable[..., ServeSim]]:
    def make(**kw: Any) -> ServeSim:
        return ServeSim(tmp_path, **kw).start()

    with stopped_at_the_end(make) as start:
        yield start
