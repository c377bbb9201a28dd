"""Faults of the experience log and its disk: an emptied, foreign, corrupt or
read-only log, lost WAL frames, a full disk, a corrupt checkpoint, conflicting
settings. Each case ends as a clear one-line error with exit code 2, or recovered,
and what was committed is never lost.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import sqlite3
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import qorl.exploration

from ._faults import (
    PYTHON,
    ScriptedRobot,
    assert_clear_error,
    frame,
    in_mount_namespace,
    in_process,
    integrity,
    learn_cmd,
    mounts_available,
    read_only,
    rows,
    run,
    small_fs,
    wait_for,
)

needs_mounts = pytest.mark.skipif(
    not mounts_available(), reason="needs a private mount namespace (unshare as root)"
)


def _slow(seconds: float) -> Callable[[dict[str, Any], dict[str, Any]], list[bytes]]:
    """Answer acts after ``seconds`` (so that a learner can be killed mid-run)."""

    def behaviour(request: dict[str, Any], reply: dict[str, Any]) -> list[bytes]:
        if request["type"] == "act":
            time.sleep(seconds)
        return [frame(reply)]

    return behaviour


def _finish(robot: ScriptedRobot, log: Path, n: int, capsys: Any, *extra: str) -> str:
    done = in_process(learn_cmd(robot.address, log, n, *extra), capsys)
    assert done.returncode == 0, done.stderr
    return done.stderr


def _kill_at(robot: ScriptedRobot, log: Path, count: int, *extra: str) -> None:
    """Start a learner and SIGKILL it once the log holds ``count`` interactions."""
    proc = subprocess.Popen(
        learn_cmd(robot.address, log, 10_000, *extra),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )

    def reached() -> bool:
        try:
            return len(rows(log)) >= count
        except sqlite3.Error:
            return False

    try:
        wait_for(reached, 60, f"{count} logged interactions")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


# ------------------------------------------------------------------ history (7)
def test_an_emptied_log_is_refused_where_a_run_was(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    log = tmp_path / "run"
    _finish(robot, log, 30, capsys)
    (log / "experience.sqlite").write_bytes(b"")  # cut to 0 bytes
    for side in ("experience.sqlite-wal", "experience.sqlite-shm"):
        (log / side).unlink(missing_ok=True)
    for extra in (("--resume",), ()):
        done = in_process(learn_cmd(robot.address, log, 40, *extra), capsys)
        assert_clear_error(
            done, "holds no run, but", "is the folder of one (run.json, 2 checkpoints"
        )
    assert len(list((log / "checkpoints").glob("step-*"))) == 2  # nothing was touched


def test_an_empty_log_has_nothing_to_resume(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "experience.sqlite").write_bytes(b"")
    done = in_process(learn_cmd(robot.address, tmp_path / "run", 5, "--resume"), capsys)
    assert_clear_error(done, "holds no run to resume")


def test_a_foreign_log_is_refused(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    first, second = tmp_path / "first", tmp_path / "second"
    _finish(robot, first, 10, capsys)
    _finish(robot, second, 12, capsys)
    shutil.copy(second / "experience.sqlite", first / "experience.sqlite")
    done = in_process(learn_cmd(robot.address, first, 20, "--resume"), capsys)
    assert_clear_error(done, "holds run", "but", "is the folder of run", "replaced by another")

    other = tmp_path / "other"
    other.mkdir()
    db = sqlite3.connect(other / "experience.sqlite")
    db.execute("CREATE TABLE photos (id INTEGER PRIMARY KEY, jpeg BLOB)")
    db.commit()
    db.close()
    done = in_process(learn_cmd(robot.address, other, 20), capsys)
    assert_clear_error(done, "is another SQLite database (tables: photos)")


# ------------------------------------------------------------------ lost steps (8)
def test_steps_lost_behind_the_robot_are_named_with_what_to_do(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot(_slow(0.005))
    log = tmp_path / "run"
    _kill_at(robot, log, 25)  # the WAL is not checkpointed into the database yet ...
    for side in ("experience.sqlite-wal", "experience.sqlite-shm"):
        (log / side).unlink()  # ... and is deleted: everything after step 0 is gone
    executed = len(robot.executed)
    done = in_process(learn_cmd(robot.address, log, 40, "--resume"), capsys)
    last = assert_clear_error(
        done,
        f"steps 0..{executed - 1} of this run were lost from the log",
        "restart the robot (it then forgets this run) and --resume to continue at step 0",
    )
    assert "re-sent" not in last
    # recovered: after the robot restarts (it forgets the run), the run continues
    address = robot.address
    robot.stop()
    fresh = scripted_robot(address=address)
    _finish(fresh, log, 40, capsys, "--resume")
    assert [r[0] for r in rows(log)] == list(range(40))
    assert integrity(log) == "ok"


# ------------------------------------------------------------------ corrupt, read-only, full (9)
def test_a_corrupt_page_is_one_line(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    log = tmp_path / "run"
    _finish(robot, log, 300, capsys)
    db = log / "experience.sqlite"
    data = bytearray(db.read_bytes())
    page = 4096
    assert len(data) > 4 * page
    data[3 * page : 3 * page + 600] = b"\xa5" * 600  # a damaged page in the steps table
    db.write_bytes(bytes(data))
    done = run(learn_cmd(robot.address, log, 400, "--resume"))
    assert_clear_error(done, str(db), "the integrity check failed", "restore it from a backup")


@needs_mounts
def test_a_read_only_log_is_one_line_and_keeps_the_data(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    log = tmp_path / "run"
    _finish(robot, log, 20, capsys)
    before = rows(log)
    done = in_mount_namespace(read_only(log), learn_cmd(robot.address, log, 40, "--resume"))
    assert_clear_error(done, "read-only")
    assert rows(log) == before and integrity(log) == "ok"
    # a new run below a read-only folder (the folder cannot even be created)
    parent = tmp_path / "ro"
    parent.mkdir()
    done = in_mount_namespace(read_only(parent), learn_cmd(robot.address, parent / "log", 5))
    assert_clear_error(done, "cannot create the log directory", "Read-only file system")
    # the robot was never asked to act
    assert robot.count("act") == 20


def _limited(limit: int) -> Callable[[], None]:
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def test_a_full_disk_stops_with_one_line_and_loses_nothing(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot]
) -> None:
    # RLIMIT_FSIZE: no file of the learner may grow beyond 400 KB, as on a full disk
    robot = scripted_robot()
    log = tmp_path / "run"
    first = run(learn_cmd(robot.address, log, 5000), preexec_fn=_limited(400_000))
    assert_clear_error(first, "experience log", "full")
    kept = rows(log)
    assert len(kept) > 20 and [r[0] for r in kept] == list(range(len(kept)))
    assert integrity(log) == "ok"
    # the disk is still full on resume: the same kind of line (after using the space the
    # WAL checkpoint freed), and nothing lost
    again = run(learn_cmd(robot.address, log, 5000, "--resume"), preexec_fn=_limited(400_000))
    assert_clear_error(again, "full")
    kept_again = rows(log)
    assert kept_again[: len(kept)] == kept and integrity(log) == "ok"
    # space again: recovered, every committed interaction still there
    done = run(learn_cmd(robot.address, log, len(kept_again) + 30, "--resume"))
    assert done.returncode == 0, done.stderr
    after = rows(log)
    assert after[: len(kept_again)] == kept_again and len(after) == len(kept_again) + 30


@needs_mounts
def test_a_small_file_system_fills_up(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot]
) -> None:
    robot = scripted_robot()
    mount, saved = tmp_path / "mnt", tmp_path / "saved"
    mount.mkdir()
    cmd = learn_cmd(robot.address, mount / "log", 5000)
    done = in_mount_namespace(small_fs(mount, 512), cmd, after=f"cp -a {mount}/log {saved}")
    assert_clear_error(done, "database or disk is full")
    kept = rows(saved)
    assert len(kept) > 20 and [r[0] for r in kept] == list(range(len(kept)))
    assert integrity(saved) == "ok"
    done = run(learn_cmd(robot.address, saved, len(kept) + 10, "--resume"))
    assert done.returncode == 0, done.stderr
    assert rows(saved)[: len(kept)] == kept


# ------------------------------------------------------------------ checkpoints (10)
def test_a_corrupt_latest_checkpoint_falls_back_to_the_previous_one(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    log = tmp_path / "run"
    _finish(robot, log, 35, capsys)
    latest, previous = sorted((log / "checkpoints").glob("step-*"))[::-1]
    (latest / "agent.npz").write_bytes(b"PK\x03\x04 damaged")
    err = _finish(robot, log, 45, capsys, "--resume")
    assert f"checkpoint at step {int(latest.name[5:])} cannot be used" in err
    assert "falling back to the previous one" in err
    assert f"resuming ps+de from the checkpoint at step {int(previous.name[5:])}" in err
    # both damaged (one of them without a checksum, as older logs have): the whole log
    for ckpt in (log / "checkpoints").glob("step-*"):
        (ckpt / "agent.npz").write_bytes(b"not an agent")
    db = sqlite3.connect(log / "experience.sqlite")
    db.execute(
        "UPDATE checkpoints SET sha256 = NULL WHERE step = (SELECT MIN(step) FROM checkpoints)"
    )
    db.commit()
    db.close()
    err = _finish(robot, log, 50, capsys, "--resume")
    assert "no checkpoint can be used; rebuilding the agent from the whole log" in err
    assert "resuming ps+de from a fresh agent + 45 logged interactions" in err
    assert [r[0] for r in rows(log)] == list(range(50))


# ------------------------------------------------------------------ settings (11)
def test_resume_with_another_seed_is_refused(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    log = tmp_path / "run"
    _finish(robot, log, 10, capsys)
    done = in_process(learn_cmd(robot.address, log, 20, "--resume", "--seed", "7"), capsys)
    assert_clear_error(done, "--seed 7 differs from the logged run's seed 0")
    assert len(rows(log)) == 10
    _finish(robot, log, 20, capsys, "--resume", "--seed", "0")  # the same seed is fine
    assert len(rows(log)) == 20


def _checkpoint_config(log: Path) -> dict[str, Any]:
    import qorl

    latest = max((log / "checkpoints").glob("step-*"), key=lambda p: int(p.name[5:]))
    return qorl.load_agent(latest / "agent.npz").get_config()


def test_the_agent_settings_are_logged_and_kept_on_resume(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    paper, library = tmp_path / "paper", tmp_path / "library"
    _finish(robot, paper, 10, capsys, "--settings", "paper")
    _finish(robot, library, 10, capsys)
    assert _checkpoint_config(paper)["tau"] == 0.02 and _checkpoint_config(paper)["gamma"] == 0.95
    assert _checkpoint_config(library)["tau"] == "auto"
    done = in_process(
        learn_cmd(robot.address, paper, 20, "--resume", "--settings", "library"), capsys
    )
    assert_clear_error(done, "--settings library differs from the logged run's paper")
    assert len(rows(paper)) == 10
    # a run logged before the option existed had the paper's values: resumed with them,
    # also when it must rebuild the agent from the log alone
    _forget(paper, "settings", "agent_config")
    err = _finish(robot, paper, 20, capsys, "--resume")
    assert "resuming ps+de from a fresh agent + 10 logged interactions" in err
    assert _checkpoint_config(paper)["tau"] == 0.02 and len(rows(paper)) == 20


def _forget(log: Path, *keys: str) -> None:
    """Make ``log`` look older: drop these meta keys and every checkpoint."""
    db = sqlite3.connect(log / "experience.sqlite")
    db.executemany("DELETE FROM meta WHERE key = ?", [(k,) for k in keys])
    db.execute("DELETE FROM checkpoints")
    db.commit()
    db.close()
    shutil.rmtree(log / "checkpoints")


def test_a_run_keeps_its_agent_settings_and_old_q_learning_runs_resume_as_they_ran(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    log = tmp_path / "q"
    _finish(robot, log, 10, capsys, "--method", "q")
    config = _checkpoint_config(log)
    assert (config["alpha_schedule"], config["exploration"]) == ("unbiased", "directed")
    db = sqlite3.connect(log / "experience.sqlite")
    (logged,) = db.execute("SELECT value FROM meta WHERE key = 'agent_config'").fetchone()
    db.close()
    assert json.loads(logged) == config  # the agent's settings in full
    # rebuilt from the log alone, from the settings it records
    _forget(log)
    _finish(robot, log, 15, capsys, "--resume", "--method", "q")
    assert _checkpoint_config(log) == config
    # a Q-learning run logged by qorl 0.2.0 records no agent settings: its library
    # defaults then were a constant step, Boltzmann exploration and Q = 0
    _forget(log, "agent_config")
    err = _finish(robot, log, 20, capsys, "--resume", "--method", "q")
    assert "resuming q from a fresh agent + 15 logged interactions" in err
    old = _checkpoint_config(log)
    assert (old["alpha_schedule"], old["exploration"], old["q_init"]) == (
        "constant",
        "boltzmann",
        0.0,
    )


def test_runs_logged_before_the_bonus_factor_was_recorded_resume_with_0_05(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    log = tmp_path / "psde"
    _finish(robot, log, 10, capsys)
    config = _checkpoint_config(log)
    assert config["epsilon_per_scale"] == qorl.exploration.EPSILON_PER_SCALE == 0.04
    # qorl 0.3.0 logged the agent's settings without the factor (0.05 S then)
    db = sqlite3.connect(log / "experience.sqlite")
    del config["epsilon_per_scale"]
    db.execute("UPDATE meta SET value = ? WHERE key = 'agent_config'", (json.dumps(config),))
    db.commit()
    db.close()
    _forget(log)
    _finish(robot, log, 15, capsys, "--resume")
    assert _checkpoint_config(log) == {**config, "epsilon_per_scale": 0.05}
    # qorl 0.2.0 logged no settings at all
    _forget(log, "agent_config")
    _finish(robot, log, 20, capsys, "--resume")
    assert _checkpoint_config(log) == {**config, "epsilon_per_scale": 0.05}


def test_the_command_prints_one_line_for_a_log_fault(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], capsys: Any
) -> None:
    robot = scripted_robot()
    log = tmp_path / "run"
    _finish(robot, log, 10, capsys)
    (log / "experience.sqlite").write_bytes(b"SQLite format 3\x00" + b"\x00" * 200)
    done = run([PYTHON, *learn_cmd(robot.address, log, 20, "--resume")[1:]])
    assert_clear_error(done, str(log / "experience.sqlite"))
