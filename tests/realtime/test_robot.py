"""Robots: the in-process simulated robot, the ZeroMQ client against the sim server,
idempotent retries, and bad replies from a misbehaving robot."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

import pytest
import zmq

from qorl.realtime.protocol import Act, Hello, Welcome, decode_reply, decode_request, encode
from qorl.realtime.robot import (
    RobotError,
    RobotNeedsReset,
    RobotRefused,
    RobotTimeout,
    StepResult,
)
from qorl.realtime.simulated_robot import SimulatedRobot
from qorl.realtime.zmq_robot import RemoteRobot, RobotProtocolError, validate_address

from ._realtime_helpers import FakeRobot, ThreadServer, free_port, frozen_lake

# FrozenLake 4x4, not slippery: start 0; 0=left 1=down 2=right 3=up; hole at 5, goal 15.
RIGHT, DOWN = 2, 1


def test_simulated_robot_is_asynchronous_and_idempotent() -> None:
    robot = SimulatedRobot(frozen_lake(), action_time=0.4, time_scale=10.0, seed=0)  # 40 ms
    first = robot.reset()
    assert (first.obs, first.step, first.episode) == (0, None, 0)
    robot.send_action(0, RIGHT)
    assert robot.pending
    assert robot.poll(0.0) is None  # 40 ms have not passed
    with pytest.raises(RobotError, match="outstanding"):
        robot.send_action(1, RIGHT)
    result = robot.wait(1.0)
    assert (result.obs, result.reward, result.terminated, result.step) == (1, 0.0, False, 0)
    robot.send_action(0, RIGHT)  # a retry of step 0: cached, the robot does not move again
    assert robot.wait(1.0).obs == 1
    robot.send_action(1, DOWN)  # 1 -> 5 is a hole: terminated
    hole = robot.wait(1.0)
    assert (hole.obs, hole.terminated) == (5, True)
    robot.send_action(2, DOWN)
    with pytest.raises(RobotNeedsReset, match="send reset"):
        robot.wait(1.0)
    robot.send_action(0, RIGHT)
    with pytest.raises(RobotRefused) as info:
        robot.wait(1.0)
    assert info.value.code == "stale_step"
    robot.close()


def test_remote_robot_handshake_and_steps(thread_server: Callable[..., ThreadServer]) -> None:
    srv = thread_server()
    robot = RemoteRobot(srv.address, timeout=1.0)
    assert (robot.n_observations, robot.n_actions) == (16, 4)
    assert robot.action_time == pytest.approx(0.4 / 40)
    status = robot.status()
    assert (status.last_step, status.episode_active, status.obs) == (None, False, None)
    assert robot.reset(timeout=2).obs == 0
    robot.send_action(0, RIGHT)
    assert robot.poll(0.0) is None
    result = robot.wait(2.0)
    assert isinstance(result, StepResult)
    assert (result.obs, result.step, result.episode) == (1, 0, 0)
    assert result.robot_sent is not None and result.robot_sent <= result.received
    # retry of the same step from a *new* client (a restarted learner): cached
    other = RemoteRobot(srv.address, timeout=1.0)
    other.send_action(0, RIGHT)
    assert other.wait(2.0).obs == 1
    assert srv.server.executed == 1
    other.send_action(0, DOWN)
    with pytest.raises(RobotRefused) as info:
        other.wait(2.0)
    assert info.value.code == "step_conflict"
    robot.send_action(1, DOWN)
    assert robot.wait(2.0).terminated
    assert robot.status() == Welcome(
        seq=robot._seq,
        robot="cupfinder-sim",
        boot=robot.boot or "",
        n_observations=16,
        n_actions=4,
        action_time=0.01,
        last_run="",
        last_step=1,
        episode=0,
        episode_active=False,
        obs=5,
    )
    robot.send_action(2, RIGHT)
    with pytest.raises(RobotNeedsReset):
        robot.wait(2.0)
    robot.close()
    other.close()


def test_server_answers_a_duplicate_request_from_its_cache(
    thread_server: Callable[..., ThreadServer],
) -> None:
    srv = thread_server()
    sock: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    sock.connect(srv.address)
    try:
        sock.send(encode(Hello(seq=1)))
        assert sock.poll(2000)
        decode_reply(sock.recv())
        sock.send(b'{"v":1,"type":"reset","seq":2}')
        assert sock.poll(2000)
        decode_reply(sock.recv())
        frame = encode(Act(seq=3, step=0, action=RIGHT))
        sock.send(frame)
        sock.send(frame)  # duplicate while executing: one reply
        sock.send(frame)
        replies = []
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            if sock.poll(50):
                replies.append(decode_reply(sock.recv()))
        assert [(r.seq, r.obs) for r in replies] == [(3, 1)]  # type: ignore[union-attr]
        sock.send(frame)  # after the fact: the cached reply again
        assert sock.poll(2000)
        assert decode_reply(sock.recv()).obs == 1  # type: ignore[union-attr]
        assert srv.server.executed == 1
        # garbage and a wrong version get errors that name the problem
        sock.send(b"\x00garbage")
        assert sock.poll(2000)
        err = json.loads(sock.recv())
        assert err["type"] == "error" and err["code"] == "malformed" and err["seq"] is None
        sock.send(b'{"v":99,"type":"act","seq":9,"step":1,"action":0}')
        assert sock.poll(2000)
        err = json.loads(sock.recv())
        assert (err["code"], err["seq"]) == ("bad_version", 9)
        assert "version 99" in err["message"]
        sock.send(encode(Act(seq=10, step=1, action=7)))
        assert sock.poll(2000)
        assert json.loads(sock.recv())["code"] == "bad_action"
    finally:
        sock.close()


def test_address_that_does_not_answer() -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    with pytest.raises(
        RobotTimeout, match=f"robot {address} did not answer hello after 3 attempts"
    ):
        RemoteRobot(address, timeout=0.1, retries=2)
    assert time.monotonic() - t0 < 5


@pytest.mark.parametrize(
    "address", ["localhost:5555", "tcp://127.0.0.1", "tcp://:80", "tcp://h:99999", 5]
)
def test_bad_addresses(address: Any) -> None:
    with pytest.raises(ValueError, match="robot address must look like"):
        validate_address(address)


def _welcome(frame: bytes, **over: Any) -> bytes:
    body = {
        "v": 1,
        "type": "welcome",
        "seq": decode_request(frame).seq,
        "robot": "fake",
        "boot": "b",
        "n_observations": 189,
        "n_actions": 6,
        "action_time": 0.01,
        "last_run": None,
        "last_step": None,
        "episode": 0,
        "episode_active": True,
        "obs": 3,
    }
    body.update(over)
    return json.dumps(body).encode()


def _answer_acts_with(extra: dict[str, Any]) -> Callable[[bytes], list[bytes]]:
    def reply(frame: bytes) -> list[bytes]:
        req = decode_request(frame)
        if req.type == "hello":
            return [_welcome(frame)]
        body: dict[str, Any] = {
            "v": 1,
            "type": "observation",
            "seq": req.seq,
            "boot": "b",
            "step": getattr(req, "step", None),
            "obs": 4,
            "reward": 0.0,
            "terminated": False,
            "truncated": False,
            "episode": 0,
        }
        body.update(extra)
        return [json.dumps(body).encode()]

    return reply


@pytest.mark.parametrize(
    ("extra", "code", "fragment"),
    [
        (
            {"obs": 189},
            "obs_out_of_range",
            "observation 189 is outside the observation space 0..188",
        ),
        ({"v": 2}, "bad_version", "protocol version 2 is not supported"),
        ({"reward": "lots"}, "malformed", "observation.reward must be a finite number"),
        ({"step": 99}, "malformed", "answered step 0 with step 99"),
    ],
)
def test_bad_replies_raise_clear_errors(
    fake_robot: Callable[..., FakeRobot], extra: dict[str, Any], code: str, fragment: str
) -> None:
    fake = fake_robot(_answer_acts_with(extra))
    robot = RemoteRobot(fake.address, timeout=0.5, retries=0)
    robot.send_action(0, 1)
    with pytest.raises(RobotProtocolError) as info:
        robot.wait(2.0)
    assert info.value.code == code
    assert fragment in str(info.value) and fake.address in str(info.value)
    robot.close()


def test_wrong_version_in_the_handshake(fake_robot: Callable[..., FakeRobot]) -> None:
    fake = fake_robot(lambda frame: [_welcome(frame, v=3)])
    with pytest.raises(RobotProtocolError, match="protocol version 3 is not supported"):
        RemoteRobot(fake.address, timeout=0.5, retries=0)


def test_late_and_duplicate_replies_are_ignored_and_retries_recover(
    fake_robot: Callable[..., FakeRobot],
) -> None:
    act_seqs: list[int] = []

    def reply(frame: bytes) -> list[bytes]:
        req = decode_request(frame)
        if req.type == "hello":
            return [_welcome(frame)]
        act_seqs.append(req.seq)
        if len(act_seqs) == 1:
            return []  # the first attempt is lost: the client must retry
        late = {
            "v": 1,
            "type": "observation",
            "seq": req.seq - 1,
            "boot": "b",
            "step": 0,
            "obs": 9,
            "reward": 0.0,
            "terminated": False,
            "truncated": False,
            "episode": 0,
        }
        # a late reply to an older request, then the answer, then a duplicate of it
        answer = _answer_acts_with({})(frame)[0]
        return [json.dumps(late).encode(), answer, answer]

    fake = fake_robot(reply)
    notices: list[str] = []
    robot = RemoteRobot(fake.address, timeout=0.2, retries=3, notify=notices.append)
    robot.send_action(0, 1)
    result = robot.wait(5.0)
    assert (result.obs, result.step) == (4, 0)
    assert act_seqs == [2, 2]  # the retry re-sent the same frame (seq 2; hello was seq 1)
    assert robot.resent == 1
    assert notices == [
        f"robot {fake.address} did not answer act step 0 (action 1) within 0.2 s; "
        "re-sending (attempt 2 of 4)"
    ]  # action_time 0.01 + timeout 0.2
    assert robot.ignored == 1  # the late reply; the duplicate is still queued
    assert robot.reset(timeout=3.0).step is None  # the reset's own answer is taken ...
    assert robot.ignored == 3  # ... after skipping the act duplicate and the reset's late reply
    robot.close()


def test_steps_are_scoped_to_a_run() -> None:
    from qorl.realtime.protocol import ProtocolError
    from qorl.realtime.robot_server import EnvRobot

    core = EnvRobot(frozen_lake(), seed=0)
    core.reset(0)
    assert core.act(1, 5, RIGHT, "run-a").obs == 1
    with pytest.raises(ProtocolError, match="older than the last executed step 5"):
        core.check_act(4, RIGHT, "run-a")
    # a new run (a fresh log) starts at step 0 on the same robot: not stale
    assert core.act(2, 0, DOWN, "run-b").obs == 5
    assert core.welcome(3).last_run == "run-b"
    # and its retry is answered from the cache
    assert core.act(4, 0, DOWN, "run-b").obs == 5


def test_an_error_without_seq_answers_the_outstanding_request(
    fake_robot: Callable[..., FakeRobot],
) -> None:
    # a robot that could not read the request answers with seq null: that is the answer,
    # not a late reply to be ignored until the request times out
    def reply(frame: bytes) -> list[bytes]:
        if decode_request(frame).type == "hello":
            return [_welcome(frame)]
        return [b'{"v":1,"type":"error","seq":null,"code":"malformed","message":"unreadable"}']

    fake = fake_robot(reply)
    robot = RemoteRobot(fake.address, timeout=5.0, retries=3)
    t0 = time.monotonic()
    robot.send_action(0, 1)
    with pytest.raises(
        RobotProtocolError, match=r"refused act seq 2: \[malformed\] unreadable"
    ) as info:
        robot.wait(10.0)
    assert info.value.code == "malformed" and time.monotonic() - t0 < 4
    assert robot.resent == 0 and robot.ignored == 0
    robot.close()


def test_a_slow_reset_waits_for_its_own_timeout(fake_robot: Callable[..., FakeRobot]) -> None:
    # a real robot answers reset only once the operator has placed it
    def reply(frame: bytes) -> list[bytes]:
        req = decode_request(frame)
        if req.type == "hello":
            return [_welcome(frame)]
        time.sleep(0.6)
        return _answer_acts_with({})(frame)

    fake = fake_robot(reply)
    patient = RemoteRobot(fake.address, timeout=0.2, retries=0, reset_timeout=3.0)
    assert patient.reset(timeout=5.0).step is None and patient.resent == 0
    patient.close()
    hasty = RemoteRobot(fake.address, timeout=0.2, retries=0)
    with pytest.raises(RobotTimeout, match="did not answer reset after 1 attempts"):
        hasty.reset(timeout=5.0)
    hasty.close()
    with pytest.raises(ValueError, match="reset_timeout must be None or a number > 0"):
        RemoteRobot(fake.address, reset_timeout=0)
