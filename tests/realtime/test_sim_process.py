"""SimRobotProcess: the command it runs, start / stop / kill, its stderr, and the context."""

from __future__ import annotations

from pathlib import Path

import zmq

from qorl.realtime.protocol import Hello, Welcome, decode_reply, encode
from qorl.realtime.sim_process import SimRobotProcess, free_loopback_address


def test_the_command_names_every_option_given() -> None:
    p = SimRobotProcess(
        "tcp://127.0.0.1:5",
        env="FrozenLake-v1",
        action_time=0.4,
        time_scale=40.0,
        seed=3,
        trace=Path("t.jsonl"),
        quiet=True,
    )
    assert p.command[1:] == [
        "-m", "qorl", "robot", "serve-sim", "--bind", "tcp://127.0.0.1:5",
        "--env", "FrozenLake-v1", "--action-time", "0.4", "--time-scale", "40.0",
        "--seed", "3", "--trace", "t.jsonl", "--quiet",
    ]  # fmt: skip
    assert free_loopback_address().startswith("tcp://127.0.0.1:")


def test_it_serves_until_stopped_and_returns_its_stderr(tmp_path: Path) -> None:
    address = free_loopback_address()
    err = tmp_path / "err.txt"
    with SimRobotProcess(address, env="FrozenLake-v1", time_scale=100.0, stderr=err) as robot:
        assert robot.alive()
        ctx = zmq.Context.instance()
        sock = ctx.socket(zmq.DEALER)
        sock.setsockopt(zmq.LINGER, 0)
        sock.connect(address)
        try:
            sock.send(encode(Hello(seq=1)))
            assert sock.poll(20_000), "no answer from the child within 20 s"
            reply = decode_reply(sock.recv())
        finally:
            sock.close()
        assert isinstance(reply, Welcome) and reply.seq == 1
    assert not robot.alive()
    assert isinstance(robot.stop(), str)  # idempotent; what the child wrote to stderr
    killed = SimRobotProcess(free_loopback_address(), env="FrozenLake-v1").start()
    killed.kill()
    assert not killed.alive() and killed.stop() == ""
