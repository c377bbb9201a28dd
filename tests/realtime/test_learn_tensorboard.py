"""`qorl learn --tensorboard DIR`: the real-time learner's scalars, read back."""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from ._realtime_helpers import ServerProcess, learn_cmd

event_accumulator = pytest.importorskip(
    "tensorboard.backend.event_processing.event_accumulator",
    reason="the dev extra installs tensorboard, whose reader this test uses",
)


def test_learn_writes_tensorboard_scalars(
    tmp_path: Path, server_process: Callable[..., ServerProcess]
) -> None:
    srv = server_process()
    board = tmp_path / "tb"
    cmd = learn_cmd(
        srv.address, tmp_path / "run", 40, "--method", "ps+de", "--tensorboard", str(board)
    )
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    acc = event_accumulator.EventAccumulator(str(board))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"train/value_updates", "realtime/backups_per_action", "realtime/planning_ms"} <= tags
    assert [e.step for e in acc.Scalars("realtime/backups_per_action")] == list(range(40))
    updates = [e.value for e in acc.Scalars("train/value_updates")]
    assert updates == sorted(updates) and updates[-1] > 0
