"""The agent after any resume, voided steps included, equals a replay of the log; and a
long run keeps the learner's memory and its metrics on disk bounded."""

from __future__ import annotations

import json
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qorl
from qorl.loop.callbacks import MetricsLog
from qorl.loop.steps import Callback, Transition
from qorl.realtime.experience_log import ExperienceLog
from qorl.realtime.learner import (
    RealTimeConfig,
    RealTimeLearner,
    replay_into,
    resume_agent,
)
from qorl.realtime.simulated_robot import SimulatedRobot
from qorl.realtime.zmq_robot import RemoteRobot

from ._faults import ScriptedRobot, frozen_lake, needs_reset


def _agent() -> Any:
    return qorl.make_agent("ps+de", 16, 4, seed=0)


def _lost_now_and_then(steps: set[int]) -> Callable[[dict[str, Any]], list[bytes] | None]:
    """A robot that has lost its episode at the first act of each step in ``steps``."""
    lost: set[int] = set()

    def intercept(request: dict[str, Any]) -> list[bytes] | None:
        if request["type"] == "act" and request["step"] in steps - lost:
            lost.add(request["step"])
            return needs_reset(request)
        return None

    return intercept


def _same_as_replay(agent: Any, log: ExperienceLog) -> None:
    replayed = _agent()
    replay_into(replayed, log, None)
    # every action chosen: completed, voided, and the pending one (to be re-sent)
    chosen = log.count() + log.void_count() + (log.intent() is not None)
    assert agent.steps == replayed.steps == chosen
    for part in ("model", "explorer"):
        live, again = getattr(agent, part).state_dict(), getattr(replayed, part).state_dict()
        assert live.keys() == again.keys()
        for key in live:
            np.testing.assert_array_equal(live[key], again[key], err_msg=f"{part}.{key}")


class _Crash(BaseException):
    """Stands for kill -9: nothing in the loop catches it."""


def _crash_on(log: ExperienceLog, nth: int) -> None:
    original = log.complete_step
    calls = {"n": 0}

    def complete(*args: Any, **kwargs: Any) -> None:
        calls["n"] += 1
        if calls["n"] == nth:
            raise _Crash
        original(*args, **kwargs)

    log.complete_step = complete  # type: ignore[method-assign]


def test_the_live_agent_equals_a_replay_of_the_log_with_voids(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot]
) -> None:
    robot = scripted_robot(intercept=_lost_now_and_then({3, 8, 9, 20}))
    remote = RemoteRobot(robot.address, timeout=1.0, retries=3)
    log = ExperienceLog(tmp_path)
    agent = _agent()
    try:
        summary = RealTimeLearner(remote, agent, log, RealTimeConfig(interactions=30)).run()
        assert summary.voided == 4 and log.void_count() == 4
        _same_as_replay(agent, log)
    finally:
        remote.close()
        log.close()


@pytest.mark.parametrize("crash_at", [4, 9, 21])
def test_the_agent_after_a_resume_equals_a_replay_of_the_log(
    tmp_path: Path, scripted_robot: Callable[..., ScriptedRobot], crash_at: int
) -> None:
    # voids before and after the checkpoints, a crash, a resume from a checkpoint
    robot = scripted_robot(intercept=_lost_now_and_then({2, 5, 6, 11, 17, 24}))
    config = RealTimeConfig(interactions=30, checkpoint_every=3)
    remote = RemoteRobot(robot.address, timeout=1.0, retries=3)
    log = ExperienceLog(tmp_path)
    _crash_on(log, crash_at)
    with pytest.raises(_Crash):
        RealTimeLearner(remote, _agent(), log, config).run()
    remote.close()
    log.close()
    remote = RemoteRobot(robot.address, timeout=1.0, retries=3)
    log = ExperienceLog(tmp_path)
    try:
        agent, _, ckpt = resume_agent(log, _agent, qorl.load_agent)
        assert ckpt is not None  # resumed from a checkpoint, not only from the log
        _same_as_replay(agent, log)  # right after the resume
        RealTimeLearner(remote, agent, log, config).run()
        assert log.count() == 30 and log.void_count() >= 5
        _same_as_replay(agent, log)  # and after the run continued
    finally:
        remote.close()
        log.close()


def test_learner_memory_is_flat_over_a_long_run(tmp_path: Path) -> None:
    # 10 bytes per interaction at most (traced Python and numpy allocations)
    robot = SimulatedRobot(frozen_lake(), action_time=0.4, time_scale=4000.0, seed=0)
    marks: dict[int, int] = {}

    class Measure(Callback):
        def on_step(self, agent: Any, transition: Transition) -> bool | None:
            if transition.interaction - 1 in (1000, 4000):
                marks[transition.interaction - 1] = tracemalloc.get_traced_memory()[0]
            return None

    with ExperienceLog(tmp_path) as log, MetricsLog(tmp_path) as metrics:
        learner = RealTimeLearner(
            robot,
            _agent(),
            log,
            RealTimeConfig(interactions=4001, checkpoint_every=1000),
            callbacks=[metrics, Measure()],
        )
        tracemalloc.start()
        try:
            learner.run()
        finally:
            tracemalloc.stop()
    growth = (marks[4000] - marks[1000]) / 3000
    assert growth < 10, f"{growth:.1f} bytes per interaction"


def test_metrics_are_rotated(tmp_path: Path) -> None:
    said: list[str] = []
    with MetricsLog(tmp_path, max_bytes=4096, say=said.append) as metrics:
        for k in range(1000):
            metrics.write(json.dumps({"step": k, "latency": 0.000243}))
    current = tmp_path / "metrics.jsonl"
    older = tmp_path / "metrics.jsonl.1"
    assert metrics.rotations > 5 and not said
    assert current.stat().st_size < 4096 and older.stat().st_size < 4096 + 100
    # the newest lines are kept, in order, across the two files
    lines = older.read_text().splitlines() + current.read_text().splitlines()
    steps = [json.loads(line)["step"] for line in lines]
    assert steps == list(range(steps[0], 1000))
