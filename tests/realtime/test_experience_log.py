"""The SQLite experience log: two-phase rows, exactly-once steps, WAL, checkpoints."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

import qorl
from qorl.realtime.experience_log import Experience, ExperienceLog, Intent


def test_wal_mode_and_synchronous(tmp_path: Path) -> None:
    with ExperienceLog(tmp_path) as log:
        assert log._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert log._db.execute("PRAGMA synchronous").fetchone()[0] == 1  # NORMAL
    with ExperienceLog(tmp_path, synchronous="full") as log:
        assert log._db.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    with pytest.raises(ValueError, match="synchronous"):
        ExperienceLog(tmp_path, synchronous="OFF")


def test_two_phase_rows(tmp_path: Path) -> None:
    log = ExperienceLog(tmp_path)
    assert log.next_step() == 0 and log.count() == 0 and log.intent() is None
    log.begin_step(0, 0, 5, 2)
    assert log.intent() == Intent(0, 0, 5, 2)
    assert log.count() == 0
    log.complete_step(0, -1.0, 7, False, False)
    log.begin_step(1, 0, 7, 4)
    log.complete_step(1, 1.0, 9, True, False)
    assert log.intent() is None
    assert list(log.experiences()) == [
        Experience(0, 0, 5, 2, -1.0, 7, False, False),
        Experience(1, 0, 7, 4, 1.0, 9, True, False),
    ]
    s, a, r, s2, term = log.arrays()
    np.testing.assert_array_equal(s, [5, 7])
    np.testing.assert_array_equal(a, [2, 4])
    np.testing.assert_array_equal(r, [-1.0, 1.0])
    np.testing.assert_array_equal(s2, [7, 9])
    np.testing.assert_array_equal(term, [False, True])
    log.close()
    # durable: a new connection sees everything
    with ExperienceLog(tmp_path) as again:
        assert again.count() == 2 and again.next_step() == 2
        assert again.last_completed() == Experience(1, 0, 7, 4, 1.0, 9, True, False)


def test_steps_cannot_be_skipped_duplicated_or_completed_twice(tmp_path: Path) -> None:
    log = ExperienceLog(tmp_path)
    with pytest.raises(ValueError, match="expected 0"):
        log.begin_step(3, 0, 1, 1)
    log.begin_step(0, 0, 1, 1)
    with pytest.raises(ValueError, match="expected 1"):
        log.begin_step(0, 0, 1, 1)
    with pytest.raises(ValueError, match="unfinished"):
        log.begin_step(1, 0, 1, 1)
    log.complete_step(0, 0.0, 2, False, False)
    with pytest.raises(ValueError, match="not an open intent"):
        log.complete_step(0, 0.0, 2, False, False)
    # the database itself refuses a duplicate step
    with pytest.raises(sqlite3.IntegrityError):
        log._db.execute(
            "INSERT INTO steps(step, episode, s, a, boot, robot_episode, t_sent) "
            "VALUES (0, 0, 0, 0, '', 0, 0)"
        )
    assert log.count() == 1


def test_void_reuses_the_step_and_records_why(tmp_path: Path) -> None:
    log = ExperienceLog(tmp_path)
    log.begin_step(0, 0, 1, 1)
    log.complete_step(0, 0.0, 2, False, False)
    log.begin_step(1, 0, 2, 3)
    log.void_step(1, "robot restarted")
    assert log.intent() is None and log.next_step() == 1 and log.count() == 1
    assert log.events() == [(1, "void", "robot restarted")]
    with pytest.raises(ValueError, match="not an open intent"):
        log.void_step(0, "completed rows cannot be voided")


def test_checkpoints_round_trip_and_prune(tmp_path: Path) -> None:
    log = ExperienceLog(tmp_path)
    agent = qorl.make_agent("ps", 4, 2, seed=0)
    agent.observe(0, 1, 1.0, 2, True)
    agent.plan(max_updates=10)
    for step in (10, 20, 30):
        ck = log.save_checkpoint(agent, step, acted=True)
        assert ck.path.exists()
    log.prune_checkpoints(keep=2)
    assert [c.step for c in log.checkpoints()] == [20, 30]
    assert not (tmp_path / "checkpoints" / "step-00000010").exists()
    latest = log.latest_checkpoint()
    assert latest is not None and latest.step == 30 and latest.acted
    loaded = qorl.load_agent(latest.path)
    np.testing.assert_array_equal(loaded.q, agent.q)
    # a checkpoint whose files vanished (crash before the rename) is skipped
    import shutil

    shutil.rmtree(latest.path.parent)
    fallback = log.latest_checkpoint()
    assert fallback is not None and fallback.step == 20


def test_voiding_drops_checkpoints_that_acted_for_the_step(tmp_path: Path) -> None:
    log = ExperienceLog(tmp_path)
    agent = qorl.make_agent("q", 4, 2, seed=0)
    for k in range(3):
        log.begin_step(k, 0, 0, 1)
        if k < 2:
            log.complete_step(k, 0.0, 0, False, False)
    log.save_checkpoint(agent, 1, acted=True)
    log.save_checkpoint(agent, 2, acted=True)
    log.void_step(2, "test")
    assert [c.step for c in log.checkpoints()] == [1]


def test_not_a_database(tmp_path: Path) -> None:
    (tmp_path / "experience.sqlite").write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(ValueError, match="not a usable experience log"):
        ExperienceLog(tmp_path)
