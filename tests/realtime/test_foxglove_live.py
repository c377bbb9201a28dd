"""The live Foxglove view: `qorl robot serve-sim` and `qorl learn --foxglove` as separate
processes, a real WebSocket client speaking the Foxglove protocol, each step's message
checked against the experience log; a client that never reads; the bounded queue."""

from __future__ import annotations

import json
import re
import subprocess
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from _started import stopped_at_the_end
from qorl.envs.cupfinder.codec import decode
from qorl.realtime.channels import SCHEMAS, TOPICS, step_message
from qorl.realtime.experience_log import ExperienceLog
from qorl.realtime.live_view import Publisher
from qorl.realtime.sim_process import SimRobotProcess, free_loopback_address

from ._realtime_helpers import free_port, learn_cmd

pytest.importorskip("foxglove", reason="needs foxglove-sdk: pip install 'qorl[viz]' (in dev)")
pytest.importorskip("websockets", reason="needs a WebSocket client: websockets (in dev)")
mcap_reader = pytest.importorskip("mcap.reader", reason="needs mcap: pip install 'qorl[viz]'")

from ._foxglove_client import FoxgloveClient, Received  # noqa: E402


class LearnerProcess:
    """``qorl learn`` as a child process; ``stop`` ends it (SIGKILL after 10 s)."""

    def __init__(self, cmd: list[str]) -> None:
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        self.stderr = ""

    def wait(self, timeout: float) -> int:
        _, self.stderr = self.proc.communicate(timeout=timeout)
        return self.proc.returncode

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stderr is not None:
            self.proc.stderr.close()


@pytest.fixture
def learner() -> Iterator[Callable[[list[str]], LearnerProcess]]:
    with stopped_at_the_end(LearnerProcess) as start:
        yield start


def _live_cmd(address: str, log: Path, n: int, port: int, *extra: str) -> list[str]:
    # the first act compiles the simulator's kernels: allow it time on a busy machine
    return learn_cmd(
        address, log, n, "--method", "ps+de", "--foxglove", f"127.0.0.1:{port}",
        "--timeout", "10", "--reset-timeout", "60", *extra,
    )  # fmt: skip


def _by_topic(received: list[Received]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for r in received:
        out.setdefault(r.topic, []).append(r.body)
    return out


class SceneRobot(SimRobotProcess):
    """``qorl robot serve-sim --scene --camera`` (CupFinder, time-scaled, quiet)."""

    def __init__(self, time_scale: float = 40.0) -> None:
        super().__init__(free_loopback_address(), time_scale=time_scale, seed=0, quiet=True)
        self.command += ["--scene", "--camera"]


@pytest.fixture
def scene_robot() -> Iterator[Callable[..., SceneRobot]]:
    with stopped_at_the_end(lambda **kw: SceneRobot(**kw).start()) as start:
        yield start


def test_each_step_on_the_live_view_matches_the_log(
    tmp_path: Path,
    scene_robot: Callable[..., SceneRobot],
    learner: Callable[[list[str]], LearnerProcess],
) -> None:
    robot = scene_robot()
    port, n = free_port(), 60
    recording = tmp_path / "live.mcap"
    proc = learner(_live_cmd(robot.address, tmp_path / "run", n, port, "--mcap", str(recording)))
    client = FoxgloveClient(port)
    try:
        client.wait_for_channels(set(TOPICS))
        # every channel is advertised with its schema
        for channel in client.channels.values():
            if channel["topic"] in SCHEMAS:
                assert channel["encoding"] == "json"
                assert channel["schemaEncoding"] == "jsonschema"
                assert channel["schemaName"] == SCHEMAS[channel["topic"]]["title"]
                assert json.loads(channel["schema"]) == SCHEMAS[channel["topic"]]
        client.subscribe_all()
        received = client.read_all(timeout=180)
    finally:
        client.close()
    assert proc.wait(60) == 0, proc.stderr
    assert "Foxglove view: " in proc.stderr and "0 dropped" in proc.stderr
    log = ExperienceLog(tmp_path / "run")
    rows = list(log.experiences())
    meta = log.meta()
    log.close()
    assert len(rows) == n
    got = _by_topic(received)

    # each step's message is the log's row for that step (the client connected before
    # the first step, so it saw every one)
    assert got["/qorl/step"] == [step_message(e) for e in rows]
    timing = got["/qorl/timing"]
    assert [t["step"] for t in timing] == list(range(n))
    assert all(t["backups"] >= 0 and 0 <= t["idle_used"] <= 1.0 + 1e-9 for t in timing)
    assert any(t["latency_ms"] is not None and t["latency_ms"] > 0 for t in timing)
    assert timing[-1]["updates"] == sum(t["updates_since_last"] for t in timing)
    # the decision of step k was made in the row's state, with the row's action
    decisions = got["/qorl/decision"]
    assert [d["step"] for d in decisions] == list(range(1, n))
    for d in decisions:
        row = rows[d["step"]]
        assert (d["s"], d["a"]) == (row.s, row.a)
        assert len(d["q"]) == len(d["probabilities"]) == len(d["bonus"]) == 6
        assert abs(sum(d["probabilities"]) - 1.0) < 1e-9
        assert all(b >= 0 for b in d["bonus"])
        assert d["q"][d["greedy"]] == max(d["q"])
    # episodes: length and return of the log's own episodes
    for e in got.get("/qorl/episode", []):
        steps = [r for r in rows if r.episode == e["episode"]]
        assert e["length"] == len(steps) and e["return"] == pytest.approx(sum(r.r for r in steps))
    # the run's settings, once
    (run,) = got["/qorl/run"]
    assert run["run"] == meta["run"] and run["method"] == "ps+de"
    assert run["settings"]["agent_config"] == meta["agent_config"]
    # what the simulator sent in extras: its readings are the logged observation's
    # sonar levels and camera cell; a scene and a camera frame with each observation
    readings = [r for r in got["/qorl/readings"] if r["step"] is not None]
    assert [r["step"] for r in readings] == list(range(n))
    for r in readings:
        front, back, cell = decode(rows[r["step"]].s2)
        assert r["readings"] == {"front": front, "back": back, "cell": cell}
    resets = [r for r in got["/qorl/readings"] if r["step"] is None]
    assert len(got["/qorl/scene"]) == len(got["/qorl/camera"]) == n + len(resets)
    frames = [r for r in received if r.topic == "/qorl/camera"]
    assert all(f.body["bytes"] > 100 for f in frames)

    # --mcap recorded the same channels while learning
    with open(recording, "rb") as fh:
        reader = mcap_reader.make_reader(fh)
        recorded: dict[str, list[dict[str, Any]]] = {}
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding == "json":
                recorded.setdefault(channel.topic, []).append(json.loads(message.data))
    assert recorded["/qorl/step"] == got["/qorl/step"]
    assert recorded["/qorl/decision"] == decisions
    assert recorded["/qorl/run"] == got["/qorl/run"]
    assert recorded["/qorl/readings"] == got["/qorl/readings"]
    with open(recording, "rb") as fh:
        summary = mcap_reader.make_reader(fh).get_summary()
    kinds = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert kinds["/qorl/scene"] == "foxglove.SceneUpdate"
    assert kinds["/qorl/camera"] == "foxglove.CompressedImage"
    assert not list(tmp_path.glob(".live.mcap.*"))


def test_a_client_that_never_reads_does_not_hold_up_learning(
    tmp_path: Path,
    scene_robot: Callable[..., SceneRobot],
    learner: Callable[[list[str]], LearnerProcess],
) -> None:
    # camera frames with every observation: megabytes for a client that reads nothing
    robot = scene_robot(time_scale=400.0)
    port, n = free_port(), 1000
    proc = learner(_live_cmd(robot.address, tmp_path / "run", n, port))
    # a small TCP window, and max_queue=1: the client stops reading its socket once one
    # frame waits unread, so the server's sends to it stall
    client = FoxgloveClient(port, max_queue=1, receive_buffer=4096)
    try:
        client.wait_for_channels(set(TOPICS))
        client.subscribe_all()
        assert proc.wait(300) == 0, proc.stderr
        late = client.read_all(timeout=30)  # what the server had sent it meanwhile
    finally:
        client.close()
    log = ExperienceLog(tmp_path / "run")
    assert log.count() == n
    log.close()
    # the stall was real: the server published on without waiting for this client
    published = int(re.search(r"Foxglove view: (\d+) messages published", proc.stderr)[1])  # type: ignore[index]
    assert published >= 5 * n and len(late) < published // 2


class _StuckSink:
    """A sink whose ``log`` blocks until released (a publisher that cannot keep up)."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.logged: list[str] = []

    def log(self, topic: str, data: bytes, log_time: int) -> None:
        self.release.wait()
        self.logged.append(topic)

    def log_run(self, message: Any, log_time: int) -> None:
        self.log("/qorl/run", b"", log_time)


def test_the_queue_drops_and_counts_instead_of_waiting() -> None:
    sink = _StuckSink()
    publisher = Publisher(sink, maxsize=4)
    try:
        accepted = [publisher.offer([("/qorl/step", {"step": k}, k)]) for k in range(100)]
        # the thread holds at most one batch, the queue four: the rest is dropped at once
        assert 4 <= sum(accepted) <= 5
        assert publisher.offered == 100 and publisher.dropped == 100 - sum(accepted)
        assert not publisher.close(timeout=0.2)  # stuck: close gives up, never hangs
    finally:
        sink.release.set()
    publisher.close(timeout=10)
    assert publisher.published == len(sink.logged) == sum(accepted)
    assert "dropped (queue full)" in publisher.describe()
    assert f"{publisher.dropped} dropped" in publisher.describe()


def test_a_busy_port_is_one_line_and_starts_nothing(
    tmp_path: Path, learner: Callable[[list[str]], LearnerProcess]
) -> None:
    import foxglove

    server = foxglove.start_server(host="127.0.0.1", port=0)
    busy = server.port
    try:
        cmd = _live_cmd("tcp://127.0.0.1:1", tmp_path / "run", 5, busy)
        proc = learner(cmd)
        assert proc.wait(60) == 2
    finally:
        server.stop()
    (line,) = proc.stderr.strip().splitlines()
    assert f"cannot serve the Foxglove view on 127.0.0.1:{busy}" in line
    assert not (tmp_path / "run").exists()


def test_a_failing_view_stops_itself_and_never_the_run() -> None:
    from qorl.realtime.experience_log import Intent
    from qorl.realtime.learner import StepMetrics
    from qorl.realtime.live_view import LiveView

    class BrokenAgent:
        updates = 0

        @property
        def q(self) -> Any:
            raise RuntimeError("no Q today")

    class OneIntentLog:
        def experiences(self, from_step: int) -> Iterator[Any]:
            yield from ()

        def intent(self) -> Intent:
            return Intent(step=1, episode=0, s=0, a=0)

    sink = _StuckSink()
    sink.release.set()
    said: list[str] = []
    view = LiveView(Publisher(sink), BrokenAgent(), OneIntentLog(), say=said.append)
    metrics = StepMetrics(0, 0, 1e-3, 5, 1e-3, 0.4, 0.01, None, 5, -1.0)
    view(metrics)
    view(metrics)
    assert said == ["the Foxglove view stopped (RuntimeError: no Q today); learning goes on"]
    assert view.publisher.close(timeout=10) and view.publisher.offered == 0


def test_a_client_that_connects_late_still_gets_the_run_settings() -> None:
    from qorl.realtime.foxglove_sinks import FoxgloveSinks

    sinks = FoxgloveSinks(server=("127.0.0.1", 0))
    closer = threading.Timer(2.0, sinks.close)
    try:
        settings = {"run": "r1", "method": "ps", "seed": 0, "settings": {"n_actions": 4}}
        sinks.log_run(settings, 1)  # before any client is there
        client = FoxgloveClient(sinks.port)
        client.wait_for_channels(set(TOPICS))
        client.subscribe_all()
        closer.start()
        got = client.read_all(timeout=10)
        client.close()
    finally:
        closer.cancel()
        if closer.is_alive():
            closer.join()
        sinks.close()
    assert [(r.topic, r.body) for r in got] == [("/qorl/run", settings)]
