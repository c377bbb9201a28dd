"""The real-time loop in-process: learning proceeds, every step is logged once, resume rebuilds."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qorl
from qorl.envs.cupfinder.codec import task_spec
from qorl.realtime.experience_log import ExperienceLog
from qorl.realtime.learner import (
    RealTimeConfig,
    RealTimeLearner,
    resume_agent,
)
from qorl.realtime.simulated_robot import SimulatedRobot

from ._realtime_helpers import StepCollector, check_chained


def _agent(seed: int = 0) -> Any:
    spec = task_spec()
    return qorl.make_agent(
        "ps+de+tr", spec.n_observations, spec.n_actions, seed=seed, potential=spec.potential
    )


def test_learning_proceeds_and_everything_is_logged(tmp_path: Path) -> None:
    robot = SimulatedRobot("qorl/CupFinder-v0", action_time=0.4, time_scale=40.0, seed=1)
    log = ExperienceLog(tmp_path)
    agent = _agent()
    collect = StepCollector()
    metrics = collect.metrics
    learner = RealTimeLearner(
        robot,
        agent,
        log,
        RealTimeConfig(interactions=80, checkpoint_every=30),
        callbacks=collect,
    )
    summary = learner.run()
    assert summary.interactions == 80 and log.count() == 80 and log.intent() is None
    assert agent.updates > 0 and np.abs(agent.q).sum() > 0
    assert agent.steps == 80
    check_chained(list(log.experiences()), log.events())
    assert [m.step for m in metrics] == list(range(80))
    assert sum(m.backups for m in metrics) == summary.action_backups
    assert all(0.0 <= m.utilisation <= 1.0 for m in metrics)
    assert all(m.action > 0 for m in metrics)
    rows = list(log.experiences())
    # a latency follows every observation that was answered by an action: not the last
    # one of the run, and not those that ended an episode (a reset came next)
    expect_none = {e.step for e in rows if e.terminated or e.truncated} | {79}
    assert {m.step for m in metrics if m.latency is None} == expect_none
    latencies = sorted(m.latency for m in metrics if m.latency is not None)
    assert summary.latency.count == len(latencies) > 0
    # the summary's percentiles come from a fixed histogram: within its 1 % bins
    median = latencies[(len(latencies) + 1) // 2 - 1]
    assert summary.percentile_latency(50) == pytest.approx(median, rel=0.011)
    assert summary.latency.max == latencies[-1]
    for m in metrics:
        if m.latency is not None:
            assert m.log_time is not None and m.agent_time is not None and m.send_time is not None
            assert m.log_time + m.agent_time + m.send_time == pytest.approx(m.latency, abs=1e-9)
    # the model holds exactly the logged experience
    assert int(agent.model.n_experiences) == 80
    assert [c.step for c in log.checkpoints()] == [60, 80]
    robot.close()
    log.close()


def test_backup_cap_is_respected(tmp_path: Path) -> None:
    robot = SimulatedRobot("qorl/CupFinder-v0", action_time=0.4, time_scale=40.0, seed=2)
    collect = StepCollector()
    metrics = collect.metrics
    with ExperienceLog(tmp_path) as log:
        RealTimeLearner(
            robot,
            _agent(),
            log,
            RealTimeConfig(interactions=30, max_backups_per_action=3),
            callbacks=collect,
        ).run()
    assert max(m.backups for m in metrics) <= 3
    assert sum(m.backups for m in metrics) > 0


@pytest.mark.parametrize("drop_final", [True, False])
def test_resume_rebuilds_model_and_exploration_exactly(tmp_path: Path, drop_final: bool) -> None:
    robot = SimulatedRobot("qorl/CupFinder-v0", action_time=0.4, time_scale=40.0, seed=3)
    log = ExperienceLog(tmp_path)
    agent = _agent()
    RealTimeLearner(robot, agent, log, RealTimeConfig(interactions=50, checkpoint_every=20)).run()
    if drop_final:  # as if the learner died after step 49: latest checkpoint is step 40
        final = log.checkpoints()[-1]
        log._drop_checkpoint(final)
    rebuilt, replayed, ckpt = resume_agent(log, _agent, qorl.load_agent)
    assert ckpt is not None
    assert (ckpt.step, replayed) == ((40, 10) if drop_final else (50, 0))
    for key, value in agent.model.state_dict().items():
        np.testing.assert_array_equal(rebuilt.model.state_dict()[key], value, err_msg=key)
    for key, value in agent.explorer.state_dict().items():
        np.testing.assert_array_equal(rebuilt.explorer.state_dict()[key], value, err_msg=key)
    assert rebuilt.steps == agent.steps == 50
    robot.close()
    log.close()


def test_fresh_replay_of_the_whole_log(tmp_path: Path) -> None:
    robot = SimulatedRobot("qorl/CupFinder-v0", action_time=0.4, time_scale=40.0, seed=4)
    log = ExperienceLog(tmp_path)
    agent = _agent()
    RealTimeLearner(robot, agent, log, RealTimeConfig(interactions=25, checkpoint_every=1000)).run()
    for ck in log.checkpoints():
        log._drop_checkpoint(ck)
    rebuilt, replayed, ckpt = resume_agent(log, _agent, qorl.load_agent)
    assert ckpt is None and replayed == 25
    np.testing.assert_array_equal(rebuilt.explorer.counts, agent.explorer.counts)
    np.testing.assert_array_equal(rebuilt.explorer.last_tried, agent.explorer.last_tried)
    for key, value in agent.model.state_dict().items():
        np.testing.assert_array_equal(rebuilt.model.state_dict()[key], value, err_msg=key)
    assert rebuilt.steps == 25 and rebuilt.updates == 0  # Q is rebuilt by planning, not replay
    robot.close()
    log.close()


def test_record_action_matches_act_side_effects() -> None:
    a1, a2 = _agent(seed=5), _agent(seed=5)
    chosen = a1.act(17)
    a2.record_action(17, chosen)
    np.testing.assert_array_equal(a1.explorer.counts, a2.explorer.counts)
    np.testing.assert_array_equal(a1.explorer.last_tried, a2.explorer.last_tried)
    assert a1.steps == a2.steps == 1
    assert a1.planner.priority(17, chosen) == a2.planner.priority(17, chosen)


def test_agent_and_robot_sizes_must_agree(tmp_path: Path) -> None:
    robot = SimulatedRobot("qorl/CupFinder-v0", time_scale=40.0, seed=0)
    with ExperienceLog(tmp_path) as log, pytest.raises(ValueError, match="agent expects 10 and 6"):
        RealTimeLearner(
            robot, qorl.make_agent("ps", 10, 6, seed=0), log, RealTimeConfig(interactions=1)
        )
    robot.close()


@pytest.mark.parametrize(
    ("kw", "fragment"),
    [
        ({"interactions": -1}, "interactions"),
        ({"interactions": 5, "plan_slice": 0.0}, "plan_slice"),
        ({"interactions": 5, "checkpoint_every": 0}, "checkpoint_every"),
        ({"interactions": 5, "max_backups_per_action": -2}, "max_backups_per_action"),
    ],
)
def test_config_validation(kw: dict[str, Any], fragment: str) -> None:
    with pytest.raises(ValueError, match=fragment):
        RealTimeConfig(**kw)
