"""The log as untrusted input, and one writer per log.

A log folder may have been altered by someone else: every path it names stays inside
it, SQLite runs with ``trusted_schema=OFF`` (and defensive mode where Python has it),
a schema object qorl never makes (a trigger, a view, another table) is refused, and
the rows are checked as the live path checks what a robot reports (contiguous steps,
the robot's reward bound, states and actions inside the run's spaces). A second
learner on a log in use is refused at once, naming who holds it. Every refusal is one
line (exit code 2) and leaves the log as it was.
"""

from __future__ import annotations

import os
import socket
import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from qorl.realtime.experience_log import ExperienceLog, ExperienceLogError

from ._faults import ScriptedRobot, assert_clear_error, in_process, learn_cmd, rows


def _run(robot: ScriptedRobot, log: Path, n: int, capsys: Any, *extra: str) -> Any:
    return in_process(learn_cmd(robot.address, log, n, *extra), capsys)


def _snapshot(log: Path) -> dict[str, bytes]:
    """Every file of the log folder and its content (what a refusal must not change)."""
    return {
        str(p.relative_to(log)): p.read_bytes()
        for p in sorted(log.rglob("*"))
        if p.is_file() and p.name != "learner.lock"
    }


def _alter(log: Path, *sql: str) -> None:
    db = sqlite3.connect(log / "experience.sqlite")
    try:
        for statement in sql:
            db.execute(statement)
        db.commit()
        db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    finally:
        db.close()


@pytest.fixture
def logged_run(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> tuple[ScriptedRobot, Path]:
    """A FrozenLake run of 30 interactions (checkpoints at 20 and 30 kept)."""
    robot = scripted_robot()
    log = tmp_path / "run"
    done = _run(robot, log, 30, capsys)
    assert done.returncode == 0, done.stderr
    return robot, log


# ------------------------------------------------------------------ paths
@pytest.mark.parametrize("where", ["absolute", "relative"])
def test_a_checkpoint_row_naming_a_folder_outside_the_log_is_refused(
    logged_run: tuple[ScriptedRobot, Path], tmp_path: Path, capsys: Any, where: str
) -> None:
    robot, log = logged_run
    victim = tmp_path / "precious"
    victim.mkdir()
    (victim / "agent.npz").write_bytes(b"not yours")
    named = str(victim) if where == "absolute" else "../../precious"
    _alter(
        log,
        "INSERT INTO checkpoints(step, path, updates, acted, created, voids) "
        f"VALUES (5, '{named}', 0, 0, 0, 0)",
    )
    before = _snapshot(log)
    # a resume would prune the oldest checkpoint (this row) at its next checkpoint
    proc = _run(robot, log, 50, capsys, "--resume")
    assert_clear_error(proc, "checkpoint", "outside")
    assert (victim / "agent.npz").read_bytes() == b"not yours"
    assert _snapshot(log) == before


def test_a_checkpoints_folder_that_is_a_link_out_of_the_log_is_refused(
    logged_run: tuple[ScriptedRobot, Path], tmp_path: Path, capsys: Any
) -> None:
    robot, log = logged_run
    elsewhere = tmp_path / "elsewhere"
    (log / "checkpoints").rename(elsewhere)
    (log / "checkpoints").symlink_to(elsewhere)
    proc = _run(robot, log, 50, capsys, "--resume")
    assert_clear_error(proc, "checkpoints", "link")
    assert sorted(p.name for p in elsewhere.iterdir()) == ["step-00000020", "step-00000030"]


# ------------------------------------------------------------------ schema
@pytest.mark.parametrize(
    "sql",
    [
        "CREATE TRIGGER forge AFTER UPDATE ON steps BEGIN "
        "UPDATE steps SET r = 1000 WHERE step = NEW.step; END",
        "CREATE VIEW everything AS SELECT * FROM steps",
        "CREATE TABLE extra (x INTEGER)",
        "CREATE INDEX slow ON steps(r)",
    ],
    ids=["trigger", "view", "table", "index"],
)
def test_a_schema_object_qorl_never_makes_is_refused(
    logged_run: tuple[ScriptedRobot, Path], capsys: Any, sql: str
) -> None:
    robot, log = logged_run
    _alter(log, sql)
    before = _snapshot(log)
    proc = _run(robot, log, 40, capsys, "--resume")
    name = sql.split()[2] if "TRIGGER" not in sql else "forge"
    assert_clear_error(proc, "unexpected", name)
    assert _snapshot(log) == before
    assert len(rows(log)) == 30


def test_sqlite_runs_with_an_untrusted_schema(tmp_path: Path) -> None:
    with ExperienceLog(tmp_path) as log:
        assert log._db.execute("PRAGMA trusted_schema").fetchone()[0] == 0


# ------------------------------------------------------------------ rows
_BAD_ROWS = [
    ("a step missing", "DELETE FROM steps WHERE step = 12", "not contiguous"),
    ("reward above the robot's bound", "UPDATE steps SET r = 5e6 WHERE step = 3", "reward"),
    ("reward not a number", "UPDATE steps SET r = 'x' WHERE step = 3", "reward"),
    ("a state outside the space", "UPDATE steps SET s2 = 16 WHERE step = 4", "outside"),
    ("an action outside the space", "UPDATE steps SET a = 9 WHERE step = 4", "outside"),
    ("an intent that is not the newest row", "UPDATE steps SET r = NULL WHERE step = 7",
     "open intent"),
    ("a void of a step the log never reached",
     "INSERT INTO voids(step, s, a, t) VALUES (99, 0, 0, 0)", "void"),
]  # fmt: skip


@pytest.mark.parametrize(("case", "sql", "needle"), _BAD_ROWS, ids=[c[0] for c in _BAD_ROWS])
def test_rows_are_checked_as_the_live_path_checks_a_robot(
    logged_run: tuple[ScriptedRobot, Path], capsys: Any, case: str, sql: str, needle: str
) -> None:
    robot, log = logged_run
    _alter(log, sql)
    before = _snapshot(log)
    proc = _run(robot, log, 40, capsys, "--resume")
    assert_clear_error(proc, needle)
    assert _snapshot(log) == before


# ------------------------------------------------------------------ one writer
def test_a_second_learner_on_a_log_in_use_is_refused_at_once(
    logged_run: tuple[ScriptedRobot, Path], capsys: Any
) -> None:
    robot, log = logged_run
    with ExperienceLog(log) as holder:  # the first learner (this process) holds the log
        before = _snapshot(log)
        proc = _run(robot, log, 40, capsys, "--resume")
        last = assert_clear_error(proc, "in use", f"pid {os.getpid()}", socket.gethostname())
        assert "since" in last
        assert _snapshot(log) == before
        assert holder.count() == 30
        with pytest.raises(ExperienceLogError, match="in use"):
            ExperienceLog(log)
    # released with the first learner: the run continues
    done = _run(robot, log, 40, capsys, "--resume")
    assert done.returncode == 0, done.stderr
    assert [r[0] for r in rows(log)] == list(range(40))
