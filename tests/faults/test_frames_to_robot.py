"""A misbehaving learner against ``qorl robot serve-sim``: the robot is never killed
by a message. Every bad frame gets an error reply (or, above the transport limit, is
dropped by ZeroMQ), and afterwards the same robot still serves a correct learner.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import zmq

from qorl.realtime.protocol import MAX_FRAME_BYTES, MAX_TRANSPORT_BYTES

from ._faults import ServeSim, frame, nested, wait_for


class Learner:
    """A raw DEALER, as a buggy or hostile learner would use."""

    def __init__(self, address: str) -> None:
        self.sock: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.DEALER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.sock.connect(address)

    def send(self, *parts: bytes) -> None:
        self.sock.send_multipart(list(parts))

    def recv(self, timeout: float = 5.0) -> dict[str, Any] | None:
        if not self.sock.poll(int(timeout * 1000)):
            return None
        reply: dict[str, Any] = json.loads(self.sock.recv())
        return reply

    def ask(self, *parts: bytes, timeout: float = 5.0) -> dict[str, Any] | None:
        self.send(*parts)
        return self.recv(timeout)

    def close(self) -> None:
        self.sock.close()


def _hello(seq: int) -> bytes:
    return frame({"v": 1, "type": "hello", "seq": seq})


_BAD_FRAMES: list[tuple[str, bytes, str, int | None]] = [
    # (case, frame, expected error code, seq the error reply carries)
    ("nested 20,000 levels under the size limit", nested(20_000, v=1, type="hello", seq=3),
     "malformed", 3),
    ("nested 40 levels", nested(40, v=1, type="hello", seq=4), "malformed", 4),
    ("over the frame limit", b'{"v":1,"type":"hello","seq":5,"pad":"' + b"x" * MAX_FRAME_BYTES
     + b'"}', "malformed", 5),
    ("truncated", b'{"v":1,"type":"hello","seq":6', "malformed", 6),
    ("not UTF-8", b'{"v":1,"type":"hello","seq":7,"client":"\xff\xfe"}', "malformed", 7),
    ("empty", b"", "malformed", None),
    ("not an object", b"[1, 2, 3]", "malformed", None),
    ("a bare string", b'"hello"', "malformed", None),
    ("no version", frame({"type": "hello", "seq": 8}), "malformed", 8),
    ("wrong version", frame({"v": 2, "type": "hello", "seq": 9}), "bad_version", 9),
    ("version true", frame({"v": True, "type": "hello", "seq": 10}), "bad_version", 10),
    ("unknown type", frame({"v": 1, "type": "dance", "seq": 11}), "bad_type", 11),
    ("seq a string", frame({"v": 1, "type": "hello", "seq": "12"}), "malformed", None),
    ("seq negative", frame({"v": 1, "type": "hello", "seq": -1}), "malformed", None),
    ("seq beyond 64 bits", b'{"v":1,"type":"hello","seq":' + b"9" * 30 + b"}", "malformed",
     None),
    ("an integer of 5000 digits", b'{"v":1,"type":"reset","seq":13,"seed":' + b"7" * 5000
     + b"}", "malformed", 13),
    ("NaN", b'{"v":1,"type":"reset","seq":14,"seed":NaN}', "malformed", 14),
    ("step a bool", frame({"v": 1, "type": "act", "seq": 15, "step": True, "action": 0}),
     "malformed", 15),
    ("action a float", frame({"v": 1, "type": "act", "seq": 16, "step": 0, "action": 1.5}),
     "malformed", 16),
    ("run a number", frame({"v": 1, "type": "act", "seq": 17, "step": 0, "action": 0, "run": 5}),
     "malformed", 17),
    ("act before any reset", frame({"v": 1, "type": "act", "seq": 18, "step": 0, "action": 0}),
     "needs_reset", 18),
]  # fmt: skip


@pytest.fixture
def robot(serve_sim: Callable[..., ServeSim]) -> ServeSim:
    server: ServeSim = serve_sim()
    probe = Learner(server.address)
    try:
        wait_for(lambda: probe.ask(_hello(1), timeout=0.5) is not None, 30, "serve-sim")
    finally:
        probe.close()
    return server


def test_every_bad_frame_is_answered_and_the_robot_serves_on(robot: ServeSim) -> None:
    learner = Learner(robot.address)
    try:
        for case, bad, code, seq in _BAD_FRAMES:
            reply = learner.ask(bad)
            assert reply is not None, f"{case}: no answer (did the robot die?)"
            assert reply["type"] == "error" and reply["code"] == code, (case, reply)
            assert reply["seq"] == seq, (case, reply)
            assert len(reply["message"]) < 500, case  # one readable line, not the frame
            served = learner.ask(_hello(100))
            assert served is not None and served["type"] == "welcome", case
        # a multi-part message, random bytes of every length
        reply = learner.ask(_hello(101), b"second part")
        assert reply is not None and reply["code"] == "malformed"
        rng = np.random.default_rng(0)
        for size in (1, 2, 7, 100, 4096, MAX_FRAME_BYTES):
            reply = learner.ask(rng.bytes(size))
            assert reply is not None and reply["type"] == "error", size
    finally:
        learner.close()
    assert robot.alive()
    err = robot.stop()
    assert "Traceback" not in err


def test_a_frame_above_the_transport_limit_is_dropped_unread(robot: ServeSim) -> None:
    hostile = Learner(robot.address)
    hostile.send(b"[" * (MAX_TRANSPORT_BYTES + 1))  # ZeroMQ drops it and the connection
    honest = Learner(robot.address)
    try:
        reply = honest.ask(_hello(1))
        assert reply is not None and reply["type"] == "welcome"
    finally:
        hostile.close()
        honest.close()
    assert robot.alive()
    assert "Traceback" not in robot.stop()


def test_duplicate_and_out_of_order_requests_are_served(robot: ServeSim) -> None:
    learner = Learner(robot.address)
    try:
        reset = frame({"v": 1, "type": "reset", "seq": 20, "seed": 0})
        first = learner.ask(reset)
        again = learner.ask(reset)  # the same request twice: the cached answer, no new episode
        assert first is not None and first["type"] == "observation"
        assert again == first
        act = frame({"v": 1, "type": "act", "seq": 21, "step": 0, "action": 2, "run": "r"})
        done = learner.ask(act)
        assert done is not None and done["step"] == 0
        older = learner.ask(frame({"v": 1, "type": "hello", "seq": 2}))  # seq goes backwards
        assert older is not None and older["type"] == "welcome" and older["last_step"] == 0
        stale = frame({"v": 1, "type": "act", "seq": 22, "step": 0, "action": 1, "run": "r"})
        conflict = learner.ask(stale)
        assert conflict is not None and conflict["code"] == "step_conflict"
        bad_action = frame({"v": 1, "type": "act", "seq": 23, "step": 1, "action": 99, "run": "r"})
        refused = learner.ask(bad_action)
        assert refused is not None and refused["code"] == "bad_action"
    finally:
        learner.close()
    assert robot.alive()
    assert "Traceback" not in robot.stop()
    assert len(robot.traced()) == 1  # one motion, whatever was asked twice
