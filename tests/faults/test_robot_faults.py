"""A misbehaving robot against ``qorl learn``: every case ends as *served* (the run
completes, every executed step logged once), *recovered* (a transient fault is
retried away), or a *clear error*: one line naming the robot and the problem, exit
code 2, after bounded retries with backoff; never a traceback or a hang, and the log
keeps exactly what was committed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from qorl.realtime.protocol import MAX_FRAME_BYTES, MAX_ROBOT_REWARD, MAX_TRANSPORT_BYTES

from ._faults import (
    ScriptedRobot,
    assert_clear_error,
    frame,
    in_process,
    integrity,
    learn_cmd,
    needs_reset,
    nested,
    rows,
    run,
)

Reply = dict[str, Any]


def _on(kind: str, change: Callable[[Reply], list[bytes]]) -> Callable[[Reply, Reply], list[bytes]]:
    """Replies to requests of ``kind`` pass through ``change``; the others are correct."""

    def behaviour(request: Reply, reply: Reply) -> list[bytes]:
        return change(reply) if request["type"] == kind else [frame(reply)]

    return behaviour


def _with(**fields: Any) -> Callable[[Reply], list[bytes]]:
    return lambda reply: [frame({**reply, **fields})]


# (case, reply kind to spoil, spoiled reply, text of the one-line error)
_BAD_REPLIES: list[tuple[str, str, Callable[[Reply], list[bytes]], str]] = [
    ("hello answered by a JSON bomb (20,000 levels, under 64 KiB)", "hello",
     lambda r: [nested(20_000, **r)], "nests 20001 levels deep"),
    ("act answered by a JSON bomb", "act", lambda r: [nested(20_000, **r)],
     "nests 20001 levels deep"),
    ("a reply over the frame limit", "act",
     lambda r: [frame({**r, "pad": "x" * MAX_FRAME_BYTES})], "exceeds the limit of 65536"),
    ("a reply over the transport limit", "act",
     lambda r: [b"[" * (MAX_TRANSPORT_BYTES + 10)], "did not answer act step 0"),
    ("random bytes", "act", lambda r: [b"\x00\x9f\x13garbage"], "not a JSON message"),
    ("truncated", "reset", lambda r: [frame(r)[:-7]], "not a JSON message"),
    ("wrong version", "act", _with(v=2), "protocol version 2 is not supported"),
    ("obs a string", "act", lambda r: [frame({**r, "obs": str(r.get("obs"))})],
     "observation.obs must be an integer"),
    ("obs outside the space", "act", _with(obs=16), "observation 16 is outside"),
    ("reward 1e308", "act", _with(reward=1e308), "observation.reward 1e+308 is outside"),
    ("reward above the bound", "act", _with(reward=2 * MAX_ROBOT_REWARD),
     "observation.reward 2000000.0 is outside"),
    ("reward NaN", "act", lambda r: [frame(r).replace(b'"reward":0.0', b'"reward":NaN')],
     "non-finite number NaN"),
    ("welcome.action_time 1e9", "hello", _with(action_time=1e9),
     "welcome.action_time must be in (0, 60] seconds, got 1000000000.0"),
    ("welcome.action_time -5", "hello", _with(action_time=-5.0),
     "welcome.action_time must be in (0, 60] seconds, got -5.0"),
    ("welcome.action_time 0", "hello", _with(action_time=0.0), "welcome.action_time must be in"),
    ("welcome.n_observations 5e7", "hello", _with(n_observations=50_000_000),
     "welcome.n_observations must be <= 10000000"),
    ("welcome.n_actions 0", "hello", _with(n_actions=0), "welcome.n_actions must be >= 1"),
    ("too many pairs", "hello", _with(n_observations=5_000_000, n_actions=5),
     "more than the limit of 10000000 pairs"),
    ("welcome with the wrong type", "hello", _with(type="observation"),
     "sent a bad message for hello"),
    ("act answered for another step", "act", lambda r: [frame({**r, "step": r["step"] + 7})],
     "answered step 0 with step 7"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("case", "kind", "spoil", "needle"), _BAD_REPLIES, ids=[c[0] for c in _BAD_REPLIES]
)
def test_a_bad_reply_ends_the_run_with_one_line(
    tmp_path: Path,
    scripted_robot: Callable[..., ScriptedRobot],
    capsys: pytest.CaptureFixture[str],
    case: str,
    kind: str,
    spoil: Callable[[Reply], list[bytes]],
    needle: str,
) -> None:
    robot = scripted_robot(_on(kind, spoil))
    start = time.monotonic()
    done = in_process(learn_cmd(robot.address, tmp_path / "run", 20), capsys)
    elapsed = time.monotonic() - start
    last = assert_clear_error(done, f"robot {robot.address}", needle)
    assert elapsed < 30, f"{case}: took {elapsed:.0f} s"
    # bounded: the request was sent at most 1 + --retries times
    assert robot.count(kind) <= 3, (case, robot.count(kind))
    if "sent a bad message" in last:
        # each unusable reply was announced as dropped, and the request re-sent
        assert done.stderr.count("; dropped") == 3, done.stderr
    log = tmp_path / "run"
    if (log / "experience.sqlite").exists():
        assert rows(log) == [], case  # nothing from a bad reply reached the log
        assert integrity(log) == "ok"


@pytest.mark.parametrize("case", [0, 9, 15], ids=lambda k: _BAD_REPLIES[k][0])
def test_the_command_itself_prints_one_line(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], case: int
) -> None:
    # the same cases through the real `qorl learn` process: no traceback on stderr
    _, kind, spoil, needle = _BAD_REPLIES[case]
    robot = scripted_robot(_on(kind, spoil))
    done = run(learn_cmd(robot.address, tmp_path / "run", 20), timeout=60)
    assert_clear_error(done, f"robot {robot.address}", needle)


def test_a_transient_bad_reply_is_dropped_and_the_run_recovers(
    tmp_path: Path,
    scripted_robot: Callable[..., ScriptedRobot],
    capsys: pytest.CaptureFixture[str],
) -> None:
    spoiled = {"n": 0}

    def once(request: Reply, reply: Reply) -> list[bytes]:
        if request["type"] == "act" and request["step"] == 3 and spoiled["n"] == 0:
            spoiled["n"] += 1
            return [b"\x00 line noise"]
        return [frame(reply)]

    robot = scripted_robot(once)
    done = in_process(learn_cmd(robot.address, tmp_path / "run", 12), capsys)
    assert done.returncode == 0, done.stderr
    assert "sent a bad message for act step 3" in done.stderr and "dropped" in done.stderr
    assert "1 bad replies dropped" in done.stderr
    logged = rows(tmp_path / "run")
    assert [r[0] for r in logged] == list(range(12))
    assert [(k, a, s2, r) for k, _s, a, r, s2, _t, _u in logged] == robot.executed


def test_needs_reset_forever_stops_after_bounded_retries_with_backoff(
    tmp_path: Path,
    scripted_robot: Callable[..., ScriptedRobot],
    capsys: pytest.CaptureFixture[str],
) -> None:
    def never_ready(request: Reply) -> list[bytes] | None:
        return needs_reset(request) if request["type"] == "act" else None

    robot = scripted_robot(intercept=never_ready)
    start = time.monotonic()
    done = in_process(learn_cmd(robot.address, tmp_path / "run", 20), capsys)
    elapsed = time.monotonic() - start
    assert_clear_error(done, "5 failed acts in a row", "cannot keep an episode going")
    assert robot.count("act") == 5 and robot.count("reset") == 5
    # backoff: 0.1, 0.2 and 0.4 s before the resets after the 2nd, 3rd and 4th failure
    assert elapsed >= 0.7
    assert "new episode in 0.4 s" in done.stderr and "new episode in 0.8 s" not in done.stderr
    assert rows(tmp_path / "run") == []


def test_a_robot_that_changes_its_boot_with_every_reply_is_not_used(
    tmp_path: Path,
    scripted_robot: Callable[..., ScriptedRobot],
    capsys: pytest.CaptureFixture[str],
) -> None:
    count = {"n": 0}

    def reboots(request: Reply, reply: Reply) -> list[bytes]:
        count["n"] += 1
        if "boot" in reply:
            reply = {**reply, "boot": f"boot-{count['n']}"}
        return [frame(reply)]

    robot = scripted_robot(reboots)
    done = in_process(learn_cmd(robot.address, tmp_path / "run", 20), capsys)
    assert_clear_error(done, "answered act step 0 as boot", "the observation is not used")
    assert rows(tmp_path / "run") == []  # no observation of a foreign boot was logged
    # resuming voids the pending step (the robot is another boot again), and the robot
    # stays unusable: it executed step 0 already, so it refuses another action for it
    again = in_process(learn_cmd(robot.address, tmp_path / "run", 20, "--resume"), capsys)
    assert_clear_error(again)
    assert "voided pending step 0" in again.stderr
    assert rows(tmp_path / "run") == []


def test_a_silent_robot_is_named_after_bounded_retries(
    tmp_path: Path,
    scripted_robot: Callable[..., ScriptedRobot],
    capsys: pytest.CaptureFixture[str],
) -> None:
    robot = scripted_robot(lambda request, reply: [])
    done = in_process(learn_cmd(robot.address, tmp_path / "run", 20), capsys)
    assert_clear_error(done, f"robot {robot.address} did not answer hello after 3 attempts")
    assert robot.count("hello") == 3


def test_a_robot_that_falls_silent_after_the_welcome(
    tmp_path: Path,
    scripted_robot: Callable[..., ScriptedRobot],
    capsys: pytest.CaptureFixture[str],
) -> None:
    robot = scripted_robot(
        lambda request, reply: [frame(reply)] if request["type"] == "hello" else []
    )
    done = in_process(learn_cmd(robot.address, tmp_path / "run", 20), capsys)
    assert_clear_error(done, "did not answer reset after 3 attempts", "--resume continues")


def test_duplicate_late_and_delayed_replies_are_served(
    tmp_path: Path,
    scripted_robot: Callable[..., ScriptedRobot],
    capsys: pytest.CaptureFixture[str],
) -> None:
    held: list[bytes] = []

    def messy(request: Reply, reply: Reply) -> list[bytes]:
        out = [frame(reply)]
        if request["type"] == "act":
            step = request["step"]
            if step % 3 == 0:
                out = out + out  # duplicated
            if step % 4 == 1 and held:
                out = [held.pop()] + out  # a late reply to an older request first
            if step % 4 == 0:
                held.append(frame(reply))
            if step == 5 and request["seq"] not in seen:
                seen.add(request["seq"])
                time.sleep(0.5)  # slower than --timeout: the learner re-sends
        return out

    seen: set[int] = set()
    robot = scripted_robot(messy)
    done = in_process(learn_cmd(robot.address, tmp_path / "run", 16), capsys)
    assert done.returncode == 0, done.stderr
    assert "re-sending" in done.stderr
    logged = rows(tmp_path / "run")
    assert [r[0] for r in logged] == list(range(16))  # each step once
    assert [(k, a, s2, r) for k, _s, a, r, s2, _t, _u in logged] == robot.executed
    summary = done.stderr.strip().splitlines()[-1]
    assert "late or duplicate replies ignored" in summary
    ignored = int(summary.split(" late or duplicate")[0].rsplit(" ", 1)[1])
    assert ignored >= 5
