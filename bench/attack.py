"""What a hostile or careless other party can do to a run: a bounded attack on loopback.

Usage::

    .venv/bin/python bench/attack.py [--seconds 120]

Everything binds and connects to 127.0.0.1 only; every attack is bounded in count and
the whole run in time (``--seconds``), and every process it starts is stopped at the
end. It prints one line per attack: what was tried and what happened, measured.

1. a client without keys against a keyed robot (``serve-sim --keys``): hello, reset
   and act, counting the replies and the robot's executed actions;
2. a client with a key pair the robot does not list: the same;
3. an impostor on the robot's port after the robot is killed (with its own keys, and
   open), claiming the robot's boot id: does the keyed learner read anything from it?
4. a keyless bind off loopback (``tcp://0.0.0.0:P``, ``tcp://*:P``): refused?
5. 100 clients at once against a robot limited to 16: how many are served;
6. one client flooding 3000 requests: how many are answered, refused, dropped, and
   the round-trip time of a well-behaved client's hello meanwhile;
7. a second learner on a log in use; a checkpoint row naming a folder outside the
   log; a trigger in the log: refused, and is the outside folder still there?
8. an agent file that inflates 1 MB into 1 GB, and a FIFO as an agent file: how long
   until refused, and how much memory the reader took.

Benchmarks are not tests: nothing is asserted; every number printed is measured.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import resource
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import zmq

from qorl.realtime.experience_log import ExperienceLog
from qorl.realtime.robot_server import RobotServer
from qorl.realtime.sim_process import SimRobotProcess, free_loopback_address
from qorl.realtime.transport import (
    LearnerKeys,
    load_learner_keys,
    load_robot_keys,
    make_keys,
    open_socket,
)
from qorl.realtime.zmq_robot import RemoteRobot

PYTHON = sys.executable


def _frame(kind: str, seq: int, **fields: Any) -> bytes:
    return json.dumps({"v": 1, "type": kind, "seq": seq, **fields}).encode()


def _client(address: str, keys: LearnerKeys | None = None) -> zmq.Socket[Any]:
    return open_socket(zmq.Context.instance(), zmq.DEALER, address, bind=False, learner_keys=keys)


def _replies(sock: zmq.Socket[bytes], wait_ms: int) -> list[dict[str, Any]]:
    got = []
    while sock.poll(wait_ms):
        got.append(json.loads(sock.recv()))
        wait_ms = 100
    return got


def _wait_serving(proc: SimRobotProcess, seconds: float = 60.0) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        err = proc.stderr
        if isinstance(err, Path) and err.exists() and "serving" in err.read_text():
            return
        time.sleep(0.05)
    raise SystemExit(f"serve-sim did not start within {seconds:g} s")


class _Thread:
    """A RobotServer (FrozenLake) in a thread of this process."""

    def __init__(self, address: str, time_scale: float = 100.0, **kw: Any) -> None:
        import gymnasium

        env = gymnasium.make("FrozenLake-v1", is_slippery=False)
        self.server = RobotServer(address, env=env, time_scale=time_scale, seed=0, **kw)
        self._stop = threading.Event()
        self.thread = threading.Thread(
            target=self.server.serve, kwargs={"should_stop": self._stop.is_set}
        )
        self.thread.start()

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=10)
        self.server.close()


def attack_link(root: Path, say: Callable[[str], None]) -> None:
    keys = root / "keys"
    robot_dir, learner_dir = make_keys(keys)
    _, other_learner = make_keys(root / "other")  # a learner key pair the robot does not list
    shutil.copy(learner_dir / "robot.key", other_learner / "robot.key")
    trace = root / "trace.jsonl"
    robot = SimRobotProcess(
        free_loopback_address(),
        env="FrozenLake-v1",
        time_scale=100.0,
        trace=trace,
        keys=robot_dir,
        stderr=root / "robot.stderr",
    ).start()
    try:
        _wait_serving(robot)
        learner = RemoteRobot(robot.address, timeout=1.0, keys=load_learner_keys(learner_dir))
        learner.reset(timeout=5)
        learner.send_action(0, 1)  # FrozenLake: down, from 0 to 4
        learner.wait(5)
        boot = learner.boot
        time.sleep(0.3)  # the robot writes its trace line just after the reply
        executed = len(trace.read_text().splitlines())
        for label, curve in (
            ("1. no keys", None),
            ("2. an unlisted key pair", load_learner_keys(other_learner)),
        ):
            sock = _client(robot.address, curve)
            for k in range(50):
                sock.send(_frame("hello", 3 * k + 1, client="x"))
                sock.send(_frame("reset", 3 * k + 2))
                sock.send(_frame("act", 3 * k + 3, step=100 + k, action=1, run="x"))
            got = _replies(sock, 1500)
            sock.close()
            now = len(trace.read_text().splitlines())
            say(
                f"{label}: 150 requests (50 hello, 50 reset, 50 act) -> {len(got)} replies, "
                f"{now - executed} actions executed by the robot"
            )
        robot.kill()
        for label, impostor_keys in (("its own keys", root / "impostor"), ("no keys", None)):
            folder = None
            if impostor_keys is not None:
                folder, _ = make_keys(impostor_keys)
                (folder / "allowed" / "learner.key").write_bytes(
                    (robot_dir / "allowed" / "learner.key").read_bytes()
                )
            fake = _Thread(robot.address, keys=None if folder is None else load_robot_keys(folder))
            fake.server.robot.boot = boot or ""
            t0 = time.perf_counter()
            learner.send_action(1, 1)
            try:
                learner.wait(10)
                outcome = "the learner READ an observation from the impostor"
            except Exception as exc:
                outcome = f"the learner read nothing: {type(exc).__name__}: {str(exc)[:200]}"
            fake.stop()
            say(
                f"3. impostor with {label} on the robot's port, same boot id: {outcome} "
                f"({time.perf_counter() - t0:.1f} s; the impostor handled "
                f"{fake.server.handled} messages)"
            )
        learner.close()
    finally:
        robot.stop()
    for bind in ("tcp://0.0.0.0:45999", "tcp://*:45999"):
        cmd = [PYTHON, "-m", "qorl", "robot", "serve-sim", "--bind", bind, "--duration", "1"]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        lines = done.stderr.strip().splitlines()
        say(
            f"4. serve-sim --bind {bind} without keys: exit {done.returncode}, "
            f"{len(lines)} line(s): {lines[-1][:160] if lines else ''}"
        )


def attack_limits(say: Callable[[str], None]) -> None:
    address = free_loopback_address()
    srv = _Thread(address, max_peers=16)
    try:
        socks = [_client(address) for _ in range(100)]
        for sock in socks:
            sock.send(_frame("hello", 1, client="x"))
        kinds: dict[str, int] = {}
        for sock in socks:
            for reply in _replies(sock, 1000):
                key = reply["type"] if reply["type"] != "error" else reply["code"]
                kinds[key] = kinds.get(key, 0) + 1
            sock.close()
        say(
            f"5. 100 clients at once, limit 16: {kinds.get('welcome', 0)} welcomed, "
            f"{kinds.get('too_many_peers', 0)} told too_many_peers "
            f"(server: {srv.server.refused_peers} requests refused)"
        )
    finally:
        srv.stop()
    time.sleep(0.2)
    address = free_loopback_address()
    srv = _Thread(address, time_scale=1.0)  # 0.4 s per action: the default limit is 100/s
    try:
        flood, good = _client(address), _client(address)
        rtts: list[float] = []
        stop = threading.Event()

        def well_behaved() -> None:
            seq = 0
            while not stop.is_set():
                seq += 1
                t0 = time.perf_counter()
                good.send(_frame("hello", seq, client="good"))
                if good.poll(2000):
                    good.recv()
                    rtts.append(time.perf_counter() - t0)
                time.sleep(0.01)

        checker = threading.Thread(target=well_behaved)
        checker.start()
        t0 = time.perf_counter()
        for k in range(3000):
            flood.send(_frame("hello", k + 1, client="flood"))
        got = _replies(flood, 1500)
        wall = time.perf_counter() - t0
        stop.set()
        checker.join()
        welcomes = sum(r["type"] == "welcome" for r in got)
        limited = sum(r.get("code") == "rate_limited" for r in got)
        rtt = np.asarray(rtts) * 1e3
        say(
            f"6. one client floods 3000 hellos (limit {srv.server.max_rate:g}/s): {welcomes} "
            f"answered, {limited} rate_limited replies, {srv.server.rate_limited} dropped "
            f"unread, in {wall:.1f} s; a well-behaved client meanwhile: {len(rtt)} hellos, "
            f"round trip p50 {np.percentile(rtt, 50):.2f} ms, max {rtt.max():.2f} ms"
        )
        flood.close()
        good.close()
    finally:
        srv.stop()


def _refusal(make: Callable[[], Any]) -> str:
    try:
        thing = make()
    except ValueError as exc:
        return f"refused: {str(exc)[:200]}"
    close = getattr(thing, "close", None)
    if close is not None:
        close()
    return "ACCEPTED"


def attack_files(root: Path, say: Callable[[str], None]) -> None:
    log_dir = root / "log"
    with ExperienceLog(log_dir) as log:
        log.run_id()
        for step in range(10):
            log.begin_step(step, 0, step % 4, 1)
            log.complete_step(step, -1.0, (step + 1) % 4, False, False)
        say(f"7a. a second learner on a log in use: {_refusal(lambda: ExperienceLog(log_dir))}")
    outside = root / "outside"
    outside.mkdir()
    (outside / "keep.txt").write_text("mine")
    db = sqlite3.connect(log_dir / "experience.sqlite")
    db.execute(
        "INSERT INTO checkpoints(step, path, updates, acted, created) VALUES (0, ?, 0, 0, 0)",
        (str(outside),),
    )
    db.commit()
    db.close()
    result = _refusal(lambda: ExperienceLog(log_dir).prune_checkpoints(keep=0))
    say(
        f"7b. a checkpoint row naming {outside.name}/ outside the log: {result}; the folder "
        f"{'is still there' if (outside / 'keep.txt').exists() else 'WAS DELETED'}"
    )
    db = sqlite3.connect(log_dir / "experience.sqlite")
    db.execute("DELETE FROM checkpoints")
    db.execute("CREATE TRIGGER forge AFTER UPDATE ON steps BEGIN UPDATE steps SET r = 1e6; END")
    db.commit()
    db.close()
    say(f"7c. a trigger in the log: {_refusal(lambda: ExperienceLog(log_dir))}")

    from qorl.agents.persistence import load_agent

    bomb = root / "bomb.npz"
    header = {
        "format": "qorl-agent", "version": 1, "class": "QLearningAgent", "n_states": 12,
        "n_actions": 3, "config": {}, "rng": {}, "potential": False,
    }  # fmt: skip
    out = io.BytesIO()
    np.lib.format.write_array(out, np.array(json.dumps(header)))
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("header.npy", out.getvalue())
        q = io.BytesIO()
        np.lib.format.write_array(q, np.zeros((12, 3)))
        with z.open("q.npy", "w", force_zip64=True) as member:
            member.write(q.getvalue())
            block = bytes(64 << 20)
            for _ in range(16):  # 1 GiB of zeros, written in blocks
                member.write(block)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    result = _refusal(lambda: load_agent(bomb))
    grew = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    say(
        f"8a. an agent file of {bomb.stat().st_size / 1e6:.1f} MB inflating to 1.07 GB: "
        f"{result[:200]} in {time.perf_counter() - t0:.3f} s, peak memory grew {grew:.0f} MB"
    )
    fifo = root / "fifo.npz"
    os.mkfifo(fifo)
    t0 = time.perf_counter()
    result = _refusal(lambda: load_agent(fifo))
    say(f"8b. a FIFO as an agent file: {result[:200]} in {time.perf_counter() - t0:.3f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=120.0, help="stop after this long")
    args = parser.parse_args()
    print(
        f"qorl attack bench: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"{platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"libzmq {zmq.zmq_version()}, SQLite {sqlite3.sqlite_version}",
        flush=True,
    )
    deadline = time.monotonic() + args.seconds

    def say(text: str) -> None:
        print(f"  {text}", flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for attack in (
            lambda: attack_link(root, say),
            lambda: attack_limits(say),
            lambda: attack_files(root, say),
        ):
            if time.monotonic() > deadline:
                say(f"stopped: --seconds {args.seconds:g} used up")
                break
            attack()


if __name__ == "__main__":
    main()
