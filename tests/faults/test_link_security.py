"""Who may talk to the robot: CURVE keys, open links on loopback only, peer and rate
limits. A foreign or unauthenticated peer can neither act, reset, read the run's state
(``welcome``) nor pass for the robot after a restart; a keyless bind off loopback is
refused in one line that says how to make keys.
"""

from __future__ import annotations

import json
import shutil
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import zmq

from qorl.realtime.transport import LearnerKeys, load_learner_keys, open_socket

from ._faults import (
    PYTHON,
    ServeSim,
    assert_clear_error,
    free_port,
    frozen_lake,
    in_process,
    learn_cmd,
    rows,
    run,
    wait_for,
)

HELLO = json.dumps({"v": 1, "type": "hello", "seq": 1, "client": "x"}).encode()
RESET = json.dumps({"v": 1, "type": "reset", "seq": 2}).encode()


def _keys(tmp: Path, name: str = "keys") -> Path:
    done = run([PYTHON, "-m", "qorl", "robot", "keys", str(tmp / name)])
    assert done.returncode == 0, done.stderr
    return tmp / name


@contextmanager
def _server(address: str, **kw: Any) -> Iterator[Any]:
    """A RobotServer (FrozenLake, 4 ms per action) in a thread of this process."""
    from qorl.realtime.robot_server import RobotServer

    server = RobotServer(address, env=frozen_lake(), time_scale=100.0, seed=0, **kw)
    stop = threading.Event()
    thread = threading.Thread(target=server.serve, kwargs={"should_stop": stop.is_set})
    thread.start()
    try:
        yield server
    finally:
        stop.set()
        thread.join(timeout=10)
        server.close()


def _dealer(address: str, keys: LearnerKeys | None = None) -> zmq.Socket[Any]:
    """A raw client (no retries, no checks); with ``keys`` a CURVE client."""
    return open_socket(zmq.Context.instance(), zmq.DEALER, address, bind=False, learner_keys=keys)


def _answers(sock: zmq.Socket[bytes], frames: list[bytes], wait_ms: int = 1500) -> list[Any]:
    for frame in frames:
        sock.send(frame)
    got = []
    while sock.poll(wait_ms):
        got.append(json.loads(sock.recv()))
        wait_ms = 200
    return got


# ------------------------------------------------------------------ keyless off loopback
@pytest.mark.parametrize("host", ["0.0.0.0", "*", "192.0.2.7"])
def test_serve_sim_refuses_a_keyless_bind_off_loopback(host: str) -> None:
    bind = f"tcp://{host}:{free_port()}"
    cmd = [PYTHON, "-m", "qorl", "robot", "serve-sim", "--bind", bind, "--duration", "1"]
    proc = run([*cmd, "--env", "FrozenLake-v1"], timeout=60)
    last = assert_clear_error(proc, "not a loopback address", "qorl robot keys")
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert bind in last


def test_learn_refuses_a_keyless_robot_off_loopback(tmp_path: Path, capsys: Any) -> None:
    log = tmp_path / "run"
    proc = in_process(learn_cmd(f"tcp://192.0.2.7:{free_port()}", log, 5), capsys)
    assert_clear_error(proc, "not a loopback address", "qorl robot keys")
    assert not log.exists()  # refused before anything was written


def test_keys_are_never_overwritten(tmp_path: Path) -> None:
    keys = _keys(tmp_path)
    secret = (keys / "robot" / "robot.key_secret").read_bytes()
    proc = run([PYTHON, "-m", "qorl", "robot", "keys", str(keys)])
    assert_clear_error(proc, "never overwritten")
    assert (keys / "robot" / "robot.key_secret").read_bytes() == secret
    assert (keys / "robot" / "robot.key_secret").stat().st_mode & 0o077 == 0


# ------------------------------------------------------------------ keyed link
def test_a_keyed_run_learns_and_a_foreign_peer_gets_nothing(
    tmp_path: Path, serve_sim: Callable[..., ServeSim], capsys: Any
) -> None:
    keys = _keys(tmp_path)
    robot = serve_sim(keys=keys / "robot")
    err = robot.stderr
    assert isinstance(err, Path)
    wait_for(lambda: err.exists() and "serving" in err.read_text(), 60, "serve-sim")
    assert "CURVE" in err.read_text()
    log = tmp_path / "run"
    done = in_process(learn_cmd(robot.address, log, 15, "--keys", str(keys / "learner")), capsys)
    assert done.returncode == 0, done.stderr
    assert len(rows(log)) == 15
    executed = len(robot.traced())
    # no keys at all, and a key pair the robot does not list: no welcome, no reset, no act
    other = _keys(tmp_path, "other") / "learner"  # a learner key pair the robot does not list
    shutil.copy(keys / "learner" / "robot.key", other / "robot.key")
    for curve in (None, load_learner_keys(other)):
        sock = _dealer(robot.address, curve)
        act = {"v": 1, "type": "act", "seq": 3, "step": 15, "action": 1, "run": "x"}
        assert _answers(sock, [HELLO, RESET, json.dumps(act).encode()]) == []
        sock.close()
    assert len(robot.traced()) == executed  # the robot did not move
    # the learner resumes over the keyed link as before
    more = in_process(
        learn_cmd(robot.address, log, 20, "--keys", str(keys / "learner"), "--resume"), capsys
    )
    assert more.returncode == 0, more.stderr
    assert [r[0] for r in rows(log)] == list(range(20))


def test_an_unlisted_learner_is_told_the_handshake_failed(tmp_path: Path) -> None:
    from qorl.realtime.robot import RobotTimeout
    from qorl.realtime.transport import load_robot_keys
    from qorl.realtime.zmq_robot import RemoteRobot

    keys, other = _keys(tmp_path), _keys(tmp_path, "other")
    address = f"tcp://127.0.0.1:{free_port()}"
    with _server(address, keys=load_robot_keys(keys / "robot")) as server:
        with pytest.raises(RobotTimeout, match="CURVE handshake failed"):
            RemoteRobot(address, timeout=0.3, retries=1, keys=load_learner_keys(other / "learner"))
        assert server.handled == 0


def test_an_impostor_on_the_robots_port_is_not_believed(tmp_path: Path) -> None:
    """The robot crashes; another process binds its port (with its own keys, or none)
    and claims the robot's boot id: the learner, holding the robot's public key, never
    completes a handshake with it, so it reads no forged observation."""
    from qorl.realtime.robot import RobotTimeout
    from qorl.realtime.transport import load_robot_keys
    from qorl.realtime.zmq_robot import RemoteRobot

    keys, impostor_keys = _keys(tmp_path), _keys(tmp_path, "impostor")
    # the impostor allows the real learner's public key, so only the robot key differs
    (impostor_keys / "robot" / "allowed" / "learner.key").write_bytes(
        (keys / "robot" / "allowed" / "learner.key").read_bytes()
    )
    address = f"tcp://127.0.0.1:{free_port()}"
    learner_keys = load_learner_keys(keys / "learner")
    with _server(address, keys=load_robot_keys(keys / "robot")):
        robot = RemoteRobot(address, timeout=0.5, retries=2, keys=learner_keys)
        boot = robot.boot
        robot.reset(timeout=5)
        robot.send_action(0, 2)
        assert robot.wait(5).step == 0
    for impostor in (load_robot_keys(impostor_keys / "robot"), None):
        with _server(address, keys=impostor) as fake:
            fake.robot.boot = boot  # it claims to be the same robot process
            robot.send_action(1, 2)
            with pytest.raises(RobotTimeout):
                robot.wait(5)
            assert fake.handled == 0
    robot.close()


# ------------------------------------------------------------------ resource limits
def test_the_robot_serves_a_bounded_number_of_peers() -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    lines: list[str] = []
    with _server(address, max_peers=2, log=lines.append) as server:
        first, second, third = (_dealer(address) for _ in range(3))
        assert [m["type"] for m in _answers(first, [HELLO])] == ["welcome"]
        assert [m["type"] for m in _answers(second, [HELLO])] == ["welcome"]
        refused = _answers(third, [HELLO, RESET])
        assert [(m["type"], m["code"]) for m in refused] == [("error", "too_many_peers")]
        assert server.refused_peers == 2 and server.robot.episode == -1  # no reset
        for sock in (first, second, third):
            sock.close()
    assert sum("too_many_peers" in line for line in lines) == 1, lines


def test_the_robot_bounds_each_peers_request_rate() -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    lines: list[str] = []
    with _server(address, max_rate=20.0, log=lines.append) as server:
        sock = _dealer(address)
        frames = [
            json.dumps({"v": 1, "type": "hello", "seq": k, "client": "x"}).encode()
            for k in range(1, 201)
        ]
        start = time.monotonic()
        answers = _answers(sock, frames)
        elapsed = time.monotonic() - start
        welcomes = sum(m["type"] == "welcome" for m in answers)
        limited = [m for m in answers if m["type"] == "error"]
        # a burst of one second's worth, then 20 per second while the flood lasted
        assert 20 <= welcomes <= 20 + 20 * elapsed + 1, (welcomes, elapsed)
        assert limited and all(m["code"] == "rate_limited" for m in limited)
        assert len(limited) <= 1 + elapsed  # at most one refusal a second
        assert server.rate_limited == 200 - welcomes
        # another client is served meanwhile
        other = _dealer(address)
        assert [m["type"] for m in _answers(other, [HELLO])] == ["welcome"]
        sock.close()
        other.close()
    assert any("rate_limited" in line for line in lines)
