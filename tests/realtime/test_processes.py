"""Learner and simulated robot as separate processes on loopback, time-scaled (10 ms/action).

The robot's ``--trace`` is its own record of every action it executed; the learner's
log must match it exactly: each executed interaction once, none invented.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import qorl
from qorl.realtime.experience_log import Experience, ExperienceLog
from qorl.realtime.protocol import decode_request

from ._realtime_helpers import (
    PYTHON,
    FakeRobot,
    ServerProcess,
    check_chained,
    free_port,
    learn_cmd,
    wait_for,
)


def _count(log_dir: Path) -> int:
    db = log_dir / "experience.sqlite"
    if not db.exists():
        return 0
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
    try:
        return int(con.execute("SELECT COUNT(*) FROM steps WHERE r IS NOT NULL").fetchone()[0])
    except sqlite3.OperationalError:  # schema not created yet
        return 0
    finally:
        con.close()


def _rows(log_dir: Path) -> tuple[list[Experience], list[tuple[int | None, str, str]]]:
    with ExperienceLog(log_dir) as log:
        return list(log.experiences()), log.events()


def _trace(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _as_trace(rows: list[Experience]) -> list[tuple[int, int, int, float, bool, bool]]:
    return [(e.step, e.a, e.s2, e.r, e.terminated, e.truncated) for e in rows]


def _trace_tuples(entries: list[dict[str, Any]]) -> list[tuple[int, int, int, float, bool, bool]]:
    return [
        (t["step"], t["action"], t["obs"], t["reward"], t["terminated"], t["truncated"])
        for t in entries
    ]


def _run(cmd: list[str], timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def test_learning_proceeds_across_processes(
    tmp_path: Path, server_process: Callable[..., ServerProcess]
) -> None:
    srv = server_process()
    log_dir = tmp_path / "run"
    done = _run(
        learn_cmd(srv.address, log_dir, 60, "--method", "ps+de+tr", "--checkpoint-every", "25")
    )
    assert done.returncode == 0, done.stderr
    assert "60 interactions this run (60 in the log)" in done.stderr
    rows, events = _rows(log_dir)
    check_chained(rows, events)
    srv.stop()
    assert _as_trace(rows) == _trace_tuples(_trace(srv.trace))  # exactly what the robot did
    metrics = [json.loads(line) for line in (log_dir / "metrics.jsonl").read_text().splitlines()]
    assert [m["step"] for m in metrics] == list(range(60))
    assert sum(m["backups"] for m in metrics) > 0
    with ExperienceLog(log_dir) as log:
        latest = log.latest_checkpoint()
        assert latest is not None and latest.step == 60
        agent = qorl.load_agent(latest.path)
    assert agent.updates > 0 and np.abs(agent.q).sum() > 0


def test_kill9_of_the_learner_then_resume_loses_and_duplicates_nothing(
    tmp_path: Path, server_process: Callable[..., ServerProcess]
) -> None:
    srv = server_process()
    log_dir = tmp_path / "run"
    # three crashes wherever SIGKILL lands (test_crash_points.py covers each point of the
    # loop deterministically)
    for kill_at in (25, 47, 63):
        extra = ("--resume",) if kill_at != 25 else ("--checkpoint-every", "20")
        proc = subprocess.Popen(
            learn_cmd(srv.address, log_dir, 500, *extra),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )

        def reached(k: int = kill_at) -> bool:
            return _count(log_dir) >= k

        try:
            wait_for(reached, 60, f"{kill_at} logged interactions")
        finally:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    done = _run(learn_cmd(srv.address, log_dir, 80, "--resume"))
    assert done.returncode == 0, done.stderr
    assert "resuming ps+de+tr from the checkpoint at step" in done.stderr
    rows, events = _rows(log_dir)
    assert len(rows) == 80
    check_chained(rows, events)
    srv.stop()
    trace = _trace_tuples(_trace(srv.trace))
    # every action the robot executed is in the log exactly once, and nothing else is
    assert _as_trace(rows) == trace
    assert any(kind == "resume" for _, kind, _ in events)


def test_a_robot_restart_mid_run_is_survived(
    tmp_path: Path, server_process: Callable[..., ServerProcess]
) -> None:
    first = server_process()
    log_dir = tmp_path / "run"
    proc = subprocess.Popen(
        learn_cmd(first.address, log_dir, 90),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    second: ServerProcess | None = None
    try:
        wait_for(lambda: _count(log_dir) >= 30, 60, "30 logged interactions")
        first.kill()  # the robot dies mid-run (kill -9) ...
        time.sleep(0.3)
        second = ServerProcess(first.port, tmp_path / "trace-second.jsonl", seed=1)
        second.start()  # ... and comes back on the same address
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if second is not None:
            second.stop()
    assert proc.returncode == 0, err
    rows, events = _rows(log_dir)
    assert len(rows) == 90
    check_chained(rows, events)
    before = _trace_tuples(_trace(first.trace))
    after = _trace_tuples(_trace(second.trace))
    assert len(after) > 0
    # the log is what the first robot reported, then what the second one did. The
    # robot writes its trace line as it hands the reply to ZeroMQ, so if it was killed
    # in between, its last traced step never reached the learner, which then voided it
    # and used the step index for the second robot's first action.
    logged = _as_trace(rows)
    voided = {step for step, kind, _ in events if kind == "void"}
    if logged[: len(before)] != before:
        assert before[-1][0] in voided
        before = before[:-1]
    assert logged == before + after
    assert len({e.boot for e in rows}) == 2
    if any(kind == "void" for _, kind, _ in events):
        assert "starting a new episode" in err


def test_an_address_that_does_not_answer(tmp_path: Path) -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    done = _run(
        [
            PYTHON,
            "-m",
            "qorl",
            "learn",
            "--robot",
            address,
            "--log",
            str(tmp_path / "x"),
            "--timeout",
            "0.2",
            "--retries",
            "1",
            "--progress",
            "none",
        ]
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    # the retry is announced, then the failure is one line naming the address
    assert lines[0] == (
        f"[learn] robot {address} did not answer hello within 0.2 s; re-sending (attempt 2 of 2)"
    )
    assert len(lines) == 2
    assert lines[1].startswith("qorl learn: error: ")
    assert f"robot {address} did not answer hello after 2 attempts" in lines[1]
    assert not (tmp_path / "x" / "experience.sqlite").exists() or _count(tmp_path / "x") == 0


def test_a_malformed_address(tmp_path: Path) -> None:
    done = _run(
        [
            PYTHON,
            "-m",
            "qorl",
            "learn",
            "--robot",
            "127.0.0.1:5555",
            "--log",
            str(tmp_path / "x"),
            "--progress",
            "none",
        ]
    )
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "qorl learn: error: robot address must look like tcp://HOST:PORT, got '127.0.0.1:5555'"
    )


def _misbehaving(
    obs: int = 3, version: int = 1, garbage: bool = False
) -> Callable[[bytes], list[bytes]]:
    """A robot that shakes hands correctly, then answers the act with a bad observation
    (out of range, another protocol version, or not JSON at all)."""

    def reply(frame: bytes) -> list[bytes]:
        req = decode_request(frame)
        if req.type == "hello":
            body: dict[str, Any] = {
                "v": 1,
                "type": "welcome",
                "seq": req.seq,
                "robot": "fake",
                "boot": "fake",
                "n_observations": 189,
                "n_actions": 6,
                "action_time": 0.01,
                "last_run": None,
                "last_step": None,
                "episode": None,
                "episode_active": False,
                "obs": None,
            }
        elif garbage and req.type == "act":
            return [b"\x00garbage from the robot"]
        else:
            body = {
                "v": version,
                "type": "observation",
                "seq": req.seq,
                "boot": "fake",
                "step": getattr(req, "step", None),
                "obs": 3 if req.type == "reset" else obs,
                "reward": 0.0,
                "terminated": False,
                "truncated": False,
                "episode": 0,
            }
        return [json.dumps(body).encode()]

    return reply


def test_bad_robot_messages_are_named_and_lose_nothing(
    tmp_path: Path,
    server_process: Callable[..., ServerProcess],
    fake_robot: Callable[..., FakeRobot],
) -> None:
    srv = server_process()
    log_dir = tmp_path / "run"
    done = _run(learn_cmd(srv.address, log_dir, 20))
    assert done.returncode == 0, done.stderr
    for fake, message in [
        (
            fake_robot(_misbehaving(obs=999)),
            "observation 999 is outside the observation space 0..188",
        ),
        (fake_robot(_misbehaving(version=7)), "protocol version 7 is not supported"),
        (fake_robot(_misbehaving(garbage=True)), "not a JSON message"),
    ]:
        # each bad reply is dropped and announced, the act re-sent after a backoff; when
        # the retries are used up the run stops naming the last problem
        bad = _run(learn_cmd(fake.address, log_dir, 40, "--resume", "--retries", "2"))
        assert bad.returncode == 2 and "Traceback" not in bad.stderr
        last = bad.stderr.strip().splitlines()[-1]
        assert last.startswith("qorl learn: error: robot ") and message in last
        assert "sent a bad message for " in last and "(3 bad in 3 attempts" in last
        assert "the log holds 20 interactions" in last
        assert _count(log_dir) == 20
    # the good robot again: the run continues to 40 with every interaction once
    done = _run(learn_cmd(srv.address, log_dir, 40, "--resume"))
    assert done.returncode == 0, done.stderr
    rows, events = _rows(log_dir)
    assert len(rows) == 40
    check_chained(rows, events)
    srv.stop()
    assert _as_trace(rows) == _trace_tuples(_trace(srv.trace))


def test_the_robot_template_speaks_the_protocol(tmp_path: Path) -> None:
    template = Path(__file__).resolve().parents[2] / "examples" / "robot_template.py"
    address = f"tcp://127.0.0.1:{free_port()}"
    robot = subprocess.Popen(
        [PYTHON, str(template), "--fake", "--bind", address],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        done = _run(learn_cmd(address, tmp_path / "run", 12))
    finally:
        robot.terminate()
        robot.wait(timeout=10)
    assert done.returncode == 0, done.stderr
    rows, events = _rows(tmp_path / "run")
    assert len(rows) == 12
    check_chained(rows, events)
    assert all(e.s2 % 21 == 20 for e in rows)  # the fake camera never sees the cup


def test_cli_refuses_to_mix_runs_and_bad_settings(
    tmp_path: Path, server_process: Callable[..., ServerProcess]
) -> None:
    srv = server_process()
    log_dir = tmp_path / "run"
    assert _run(learn_cmd(srv.address, log_dir, 5)).returncode == 0
    again = _run(learn_cmd(srv.address, log_dir, 10))  # no --resume on an existing run
    assert again.returncode == 2
    assert "already holds a run (5 interactions); pass --resume" in again.stderr
    other = _run(learn_cmd(srv.address, log_dir, 10, "--resume", "--method", "q"))
    assert (
        other.returncode == 2
        and "--method q differs from the logged run's ps+de+tr" in other.stderr
    )
    for flag, value, message in [
        ("--reset-timeout", "0", "--reset-timeout must be > 0 seconds, got 0.0"),
        ("--retries", "-1", "--retries must be >= 0, got -1"),
    ]:
        bad = _run(learn_cmd(srv.address, tmp_path / "bad", 10, flag, value))
        assert bad.returncode == 2 and bad.stderr.strip() == f"qorl learn: error: {message}"
    missing = _run(learn_cmd(srv.address, tmp_path / "nothing", 10, "--resume"))
    assert missing.returncode == 2 and "holds no experience log to resume" in missing.stderr
    assert _count(log_dir) == 5
    busy = _run([PYTHON, "-m", "qorl", "robot", "serve-sim", "--bind", srv.address, "--quiet"])
    assert busy.returncode == 2
    assert f"cannot bind robot server to '{srv.address}'" in busy.stderr
    scale = _run([PYTHON, "-m", "qorl", "robot", "serve-sim", "--time-scale", "0"])
    assert scale.returncode == 2 and "--time-scale must be > 0, got 0.0" in scale.stderr
