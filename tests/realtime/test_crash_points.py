"""A learner crash at every point of the loop, then a resume: each interaction exactly once.

``test_processes.py`` kills a real learner process with SIGKILL at whatever moment the
signal lands; this test makes the moment deterministic. It raises a ``BaseException``
(nothing in the loop catches it, as nothing survives a ``kill -9``) just before or just
after each statement that commits to the log, talks to the robot, or checkpoints, then
drops the learner's robot connection and log handle like a dead process would, and
resumes with a fresh connection, log handle and agent. The robot (a ``RobotServer`` in a
thread) keeps running and records what it executed; the log must equal that record.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import qorl
from qorl.realtime.experience_log import ExperienceLog
from qorl.realtime.learner import RealTimeConfig, RealTimeLearner, resume_agent
from qorl.realtime.zmq_robot import RemoteRobot

from ._realtime_helpers import ThreadServer, check_chained, frozen_lake


class _Crash(BaseException):
    """Stands for ``kill -9``: not an Exception, so no handler in the loop sees it."""


def _agent() -> Any:
    return qorl.make_agent("ps+de", 16, 4, seed=0)


def _arm(obj: Any, name: str, when: str, nth: int) -> None:
    """Make the ``nth`` call of ``obj.name`` raise _Crash ``before`` or ``after`` it runs."""
    original: Callable[..., Any] = getattr(obj, name)
    calls = 0

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        nonlocal calls
        calls += 1
        if calls == nth and when == "before":
            raise _Crash(f"{name} {when} #{nth}")
        out = original(*args, **kwargs)
        if calls == nth:
            raise _Crash(f"{name} {when} #{nth}")
        return out

    setattr(obj, name, wrapper)


_POINTS = [
    ("log", "begin_step", "before"),  # action chosen, nothing committed
    ("log", "begin_step", "after"),  # intent committed, action not sent
    ("robot", "send_action", "after"),  # action sent, outcome not received
    ("log", "complete_step", "before"),  # outcome received, not committed
    ("log", "complete_step", "after"),  # outcome committed, agent has not seen it
    ("log", "save_checkpoint", "after"),  # checkpoint committed
    ("robot", "start_reset", "after"),  # reset sent, first observation not received
]
#: which call crashes: early (first episode) and later (after resets and checkpoints);
#: resets are rarer than steps, so their later crash is the third reset
_CASES = [
    (*point, nth) for point in _POINTS for nth in ((2, 3) if point[1] == "start_reset" else (2, 5))
]


@pytest.mark.parametrize(("target", "name", "when", "nth"), _CASES)
def test_crash_then_resume_keeps_every_interaction_exactly_once(
    tmp_path: Path, target: str, name: str, when: str, nth: int
) -> None:
    trace = io.StringIO()
    # FrozenLake (not slippery): episodes end often, so resets and terminal steps are crossed
    server = ThreadServer(frozen_lake(), time_scale=100.0, seed=0, trace=trace)
    total = 30
    config = RealTimeConfig(interactions=total, checkpoint_every=3)
    try:
        robot = RemoteRobot(server.address, timeout=1.0, retries=5)
        log = ExperienceLog(tmp_path)
        learner = RealTimeLearner(robot, _agent(), log, config)
        _arm(log if target == "log" else robot, name, when, nth)
        with pytest.raises(_Crash):
            learner.run()
        crashed_at = log.count()
        robot.close()  # the dead process's socket and database handle go away
        log.close()
        assert crashed_at < total

        robot = RemoteRobot(server.address, timeout=1.0, retries=5)
        log = ExperienceLog(tmp_path)
        agent, _replayed, _ckpt = resume_agent(log, _agent, qorl.load_agent)
        summary = RealTimeLearner(robot, agent, log, config).run()
        rows, events = list(log.experiences()), log.events()
        robot.close()
        log.close()
    finally:
        server.stop()
    assert len(rows) == total and summary.total_interactions == total
    check_chained(rows, events)
    kinds = [kind for _, kind, _ in events]
    assert "void" not in kinds  # the robot never restarted: nothing is voided
    if (name, when) in {
        ("begin_step", "after"),
        ("send_action", "after"),
        ("complete_step", "before"),
    }:
        assert "resend" in kinds  # the pending action was re-sent, not chosen again
    executed = [json.loads(line) for line in trace.getvalue().splitlines()]
    # what the robot executed is in the log exactly once, and nothing else is
    assert [(e.step, e.a, e.s2, e.r, e.terminated, e.truncated) for e in rows] == [
        (t["step"], t["action"], t["obs"], t["reward"], t["terminated"], t["truncated"])
        for t in executed
    ]
    # the resumed agent's model and step counter hold exactly the logged experience
    assert int(agent.model.n_experiences) == total
    assert agent.steps == total
