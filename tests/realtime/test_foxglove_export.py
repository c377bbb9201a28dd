"""`qorl log export DIR --format mcap`: the experience log as MCAP, read back with the
``mcap`` reader; an older log; a damaged log; the missing extra."""

from __future__ import annotations

import importlib.util
import json
import sqlite3
import sys
from pathlib import Path
from typing import Any

import pytest

from qorl.agents.registry import make_agent
from qorl.cli import main
from qorl.realtime.channels import SCHEMAS, step_message
from qorl.realtime.experience_log import ExperienceLog

pytest.importorskip("foxglove", reason="needs foxglove-sdk: pip install 'qorl[viz]' (in dev)")
mcap_reader = pytest.importorskip("mcap.reader", reason="needs mcap: pip install 'qorl[viz]'")

#: (episode, s, a, r, s2, terminated, truncated) of the synthetic run below
_ROWS = [
    (0, 0, 1, 0.0, 4, False, False),
    (0, 4, 2, -1.0, 5, False, False),
    (0, 5, 2, 1.0, 15, True, False),  # episode 0: length 3, return 0
    (1, 0, 3, -0.5, 0, False, False),
    (1, 0, 1, 0.25, 4, False, True),  # episode 1: length 2, return -0.25 (truncated)
    (2, 0, 1, 2.0, 4, False, False),  # episode 2 is interrupted by a robot restart
    (3, 0, 0, 0.0, 0, False, False),
]


def _synthetic_log(directory: Path) -> ExperienceLog:
    """A log written through the learner's API: steps, a void, checkpoints, events."""
    log = ExperienceLog(directory)
    log.set_meta({"method": "ps", "seed": 3, "n_observations": 16, "n_actions": 4})
    log.run_id()
    agent = make_agent("ps", 16, 4, seed=0)
    for step, (episode, s, a, r, s2, term, trunc) in enumerate(_ROWS):
        if step == 2:
            log.save_checkpoint(agent, step, acted=False)
        if step == 6:  # a voided intent, then the step index is reused
            log.begin_step(step, episode, 9, 3, boot="b1", robot_episode=episode)
            log.void_step(step, "the robot restarted")
            log.event("new-episode", step, "robot restarted")
        log.begin_step(step, episode, s, a, boot="b2" if step >= 6 else "b1", robot_episode=episode)
        log.complete_step(step, r, s2, term, trunc)
    log.save_checkpoint(agent, len(_ROWS), acted=False)
    return log


def _read(path: Path) -> tuple[dict[str, list[tuple[int, dict[str, Any]]]], Any]:
    """Messages by topic (log time, decoded JSON) and the file's summary."""
    by_topic: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    with open(path, "rb") as fh:
        reader = mcap_reader.make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append(
                (message.log_time, json.loads(message.data))
            )
    return by_topic, summary


def _export(log_dir: Path, out: Path, capsys: Any) -> tuple[int, str]:
    capsys.readouterr()
    rc = main(["log", "export", str(log_dir), "--format", "mcap", "--out", str(out)])
    return rc, capsys.readouterr().err


def test_export_round_trips_every_step_and_the_run(tmp_path: Path, capsys: Any) -> None:
    log = _synthetic_log(tmp_path / "run")
    rows = list(log.experiences())
    times = list(log.step_times())
    meta, voids, checkpoints = log.meta(), log.voids(), log.checkpoints()
    log.close()
    out = tmp_path / "run.mcap"
    rc, err = _export(tmp_path / "run", out, capsys)
    assert rc == 0, err
    assert "7 steps, 3 episodes, 1 voided intents, 2 checkpoints, 2 events" in err
    got, summary = _read(out)

    # every step once, with the row's values, stamped when its outcome was committed
    steps = got["/qorl/step"]
    assert [body for _, body in steps] == [step_message(e) for e in rows]
    assert [body["step"] for _, body in steps] == list(range(len(_ROWS)))
    assert [(b["s"], b["a"], b["r"], b["s2"]) for _, b in steps] == [r[1:5] for r in _ROWS]
    assert [t for t, _ in steps] == [round(t_obs * 1e9) for _, _, t_obs in times]
    # the episodes, by hand: lengths, returns, how they ended, trailing means
    episodes = [body for _, body in got["/qorl/episode"]]
    assert [(e["episode"], e["length"], e["return"], e["ended"]) for e in episodes] == [
        (0, 3, 0.0, "terminated"),
        (1, 2, -0.25, "truncated"),
        (2, 1, 2.0, "interrupted"),
    ]
    assert [e["trailing_mean_return"] for e in episodes] == [0.0, -0.125, 1.75 / 3]
    # the voided intent, the checkpoints, the events and the settings, once each
    assert [b for _, b in got["/qorl/void"]] == [{"id": 1, "step": 6, "s": 9, "a": 3}]
    assert [b["step"] for _, b in got["/qorl/checkpoint"]] == [c.step for c in checkpoints]
    assert [b["sha256"] for _, b in got["/qorl/checkpoint"]] == [c.sha256 for c in checkpoints]
    events = [(b["step"], b["kind"]) for _, b in got["/qorl/event"]]
    assert events == [(6, "void"), (6, "new-episode")]
    assert len(voids) == 1
    ((_, run),) = got["/qorl/run"]
    assert run["run"] == meta["run"] and run["method"] == "ps" and run["seed"] == 3
    assert run["settings"]["n_actions"] == 4
    # JSON channels with the schemas the live view uses
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "json"
        assert schema.encoding == "jsonschema"
        assert json.loads(schema.data) == SCHEMAS[channel.topic]
        assert schema.name == SCHEMAS[channel.topic]["title"]
    assert {c.topic for c in summary.channels.values()} == {
        "/qorl/run",
        "/qorl/step",
        "/qorl/episode",
        "/qorl/void",
        "/qorl/checkpoint",
        "/qorl/event",
    }
    # a second export replaces the file with the same content
    first = out.read_bytes()
    rc, err = _export(tmp_path / "run", out, capsys)
    assert rc == 0, err
    assert _read(out)[0] == got and len(out.read_bytes()) == len(first)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "run.mcap"]


def _first_release_log(directory: Path) -> None:
    """A log as the first release of the format wrote it: no ``voids`` table, no
    checkpoint checksums, no run id, no agent settings in ``meta`` (qorl 0.2.0)."""
    directory.mkdir()
    db = sqlite3.connect(directory / "experience.sqlite")
    db.executescript(
        """
        CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
        CREATE TABLE steps (
            step INTEGER PRIMARY KEY, episode INTEGER NOT NULL, s INTEGER NOT NULL,
            a INTEGER NOT NULL, r REAL, s2 INTEGER, terminated INTEGER, truncated INTEGER,
            boot TEXT NOT NULL, robot_episode INTEGER NOT NULL, t_sent REAL NOT NULL,
            t_observed REAL);
        CREATE TABLE checkpoints (
            step INTEGER PRIMARY KEY, path TEXT NOT NULL, updates INTEGER NOT NULL,
            acted INTEGER NOT NULL, created REAL NOT NULL);
        CREATE TABLE events (
            id INTEGER PRIMARY KEY AUTOINCREMENT, t REAL NOT NULL, step INTEGER,
            kind TEXT NOT NULL, detail TEXT NOT NULL);
        """
    )
    db.executemany(
        "INSERT INTO meta VALUES (?, ?)",
        [(k, json.dumps(v)) for k, v in {"method": "q", "seed": 0, "n_actions": 4}.items()],
    )
    db.executemany(
        "INSERT INTO steps VALUES (?, ?, ?, ?, ?, ?, ?, ?, '', 0, ?, ?)",
        [(k, 0, k, 1, -1.0, k + 1, 0, 0, 100.0 + k, 100.5 + k) for k in range(5)],
    )
    db.commit()
    db.close()


def test_a_log_of_an_older_version_exports(tmp_path: Path, capsys: Any) -> None:
    _first_release_log(tmp_path / "old")
    rc, err = _export(tmp_path / "old", tmp_path / "old.mcap", capsys)
    assert rc == 0, err
    got, _ = _read(tmp_path / "old.mcap")
    assert [b["step"] for _, b in got["/qorl/step"]] == [0, 1, 2, 3, 4]
    assert [b["s2"] for _, b in got["/qorl/step"]] == [1, 2, 3, 4, 5]
    assert [t for t, _ in got["/qorl/step"]] == [round((100.5 + k) * 1e9) for k in range(5)]
    ((_, run),) = got["/qorl/run"]
    assert (run["run"], run["method"], run["seed"]) == ("", "q", 0)
    # the unfinished episode is not an episode yet
    assert "/qorl/episode" not in got


def test_a_damaged_log_is_one_line_and_leaves_no_file(tmp_path: Path, capsys: Any) -> None:
    _synthetic_log(tmp_path / "run").close()
    (tmp_path / "run" / "experience.sqlite").write_bytes(b"SQLite format 3\x00" + b"\x00" * 300)
    for name in ("experience.sqlite-wal", "experience.sqlite-shm"):
        (tmp_path / "run" / name).unlink(missing_ok=True)
    out = tmp_path / "out"
    out.mkdir()
    old = out / "kept.mcap"
    old.write_bytes(b"an earlier export")
    for target in (out / "new.mcap", old):
        rc, err = _export(tmp_path / "run", target, capsys)
        assert rc == 2
        (line,) = err.strip().splitlines()
        assert line.startswith("qorl log: error:") and "experience.sqlite" in line
        assert "Traceback" not in err
    assert sorted(p.name for p in out.iterdir()) == ["kept.mcap"]
    assert old.read_bytes() == b"an earlier export"
    if importlib.util.find_spec("rosbags") is not None:
        capsys.readouterr()
        args = ["log", "export", str(tmp_path / "run"), "--format", "ros2"]
        rc = main([*args, "--out", str(out / "bag")])
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and "experience.sqlite" in line
        assert sorted(p.name for p in out.iterdir()) == ["kept.mcap"]
    # not a log at all
    rc, err = _export(tmp_path / "nothing", out / "new.mcap", capsys)
    assert rc == 2 and "holds no experience log" in err
    assert not (tmp_path / "nothing").exists()


def test_without_the_extra_the_commands_say_how_to_install_it(
    tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    _synthetic_log(tmp_path / "run").close()
    monkeypatch.setitem(sys.modules, "foxglove", None)  # import foxglove fails
    rc, err = _export(tmp_path / "run", tmp_path / "run.mcap", capsys)
    assert rc == 2 and "pip install 'qorl[viz]'" in err and len(err.strip().splitlines()) == 1
    rc = main(
        ["learn", "--robot", "tcp://127.0.0.1:1", "--log", str(tmp_path / "new"), "--foxglove"]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "pip install 'qorl[viz]'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "new").exists() and not (tmp_path / "run.mcap").exists()


def test_the_ros2_bag_holds_the_same_messages_as_the_mcap_file(tmp_path: Path, capsys: Any) -> None:
    rosbag2 = pytest.importorskip("rosbags.rosbag2", reason="needs rosbags (qorl[rosbag], dev)")
    from rosbags.typesys import Stores, get_typestore

    log = _synthetic_log(tmp_path / "run")
    rows = list(log.experiences())
    log.close()
    bag = tmp_path / "run-bag"
    capsys.readouterr()
    rc = main(["log", "export", str(tmp_path / "run"), "--format", "ros2", "--out", str(bag)])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "7 steps, 3 episodes, 1 voided intents, 2 checkpoints, 2 events" in err
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    from_bag: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    with rosbag2.Reader(bag) as reader:
        assert {c.msgtype for c in reader.connections} == {"std_msgs/msg/String"}
        for connection, timestamp, raw in reader.messages():
            text = typestore.deserialize_cdr(raw, connection.msgtype).data
            from_bag.setdefault(connection.topic, []).append((timestamp, json.loads(text)))
    assert [body for _, body in from_bag["/qorl/step"]] == [step_message(e) for e in rows]
    rc, err = _export(tmp_path / "run", tmp_path / "run.mcap", capsys)
    assert rc == 0, err
    from_mcap, _ = _read(tmp_path / "run.mcap")
    assert from_bag == {
        topic: sorted(msgs, key=lambda m: m[0]) for topic, msgs in from_mcap.items()
    }
    # a bag is a new directory: an existing one is refused, nothing is left behind
    rc = main(["log", "export", str(tmp_path / "run"), "--format", "ros2", "--out", str(bag)])
    err = capsys.readouterr().err
    assert rc == 2 and "exists" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "run-bag", "run.mcap"]
