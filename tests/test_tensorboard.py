"""TensorBoard logging: the event files written during training read back with
TensorBoard's own reader."""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import qorl
from qorl.agents.base import Agent
from qorl.evaluation import TablePolicy, evaluate
from qorl.loop.core import NO_INFO
from qorl.loop.steps import EpisodeRecord, StepMetrics
from qorl.tensorboard import MissingExtraError, TensorBoardCallback
from qorl.training import Callback, Transition, train

event_accumulator = pytest.importorskip(
    "tensorboard.backend.event_processing.event_accumulator",
    reason="the dev extra installs tensorboard, whose reader this test uses",
)


def _read(log_dir: Path) -> dict[str, list[tuple[int, float]]]:
    acc = event_accumulator.EventAccumulator(str(log_dir))
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


class Snapshots(Callback):
    """Keeps what the TensorBoard callback should have written, to compare."""

    def __init__(self, every: int) -> None:
        self.every = every
        self.updates: dict[int, int] = {}
        self.policies: dict[int, np.ndarray] = {}
        self.window: list[Transition] = []
        self.planning: dict[int, float] = {}

    def on_step(self, agent: Agent, transition: Transition) -> bool | None:
        self.window.append(transition)
        if transition.interaction % self.every == 0:
            self.updates[transition.interaction] = agent.updates
            self.policies[transition.interaction] = agent.greedy_policy()
            self.planning[transition.interaction] = (
                1e3 * sum(t.planning_seconds for t in self.window) / len(self.window)
            )
            self.window = []
        return None


def test_training_scalars_read_back(tmp_path: Path) -> None:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    eval_env = gym.make("FrozenLake-v1", is_slippery=True)
    agent = qorl.make_agent("ps+de", n_states=16, n_actions=4, seed=0, tau=0.1)
    snaps = Snapshots(every=250)
    with TensorBoardCallback(
        tmp_path / "run", log_every=250, eval_env=eval_env, eval_every=250, eval_episodes=20
    ) as tb:
        records = train(agent, env, interactions=1000, seed=0, callbacks=[tb, snaps])
        records += train(agent, env, interactions=500, callbacks=[tb, snaps])  # continued
    scalars = _read(tmp_path / "run")
    assert set(scalars) == {
        "episode/return",
        "episode/length",
        "train/value_updates",
        "train/updates_per_step",
        "train/planning_ms_per_step",
        "eval/mean_return",
        "eval/std_return",
        "eval/mean_length",
        "eval/exact_return",
    }  # FrozenLake reports no success: no eval/success_rate
    assert scalars["episode/return"] == [(r.interactions, r.total_reward) for r in records]
    assert scalars["episode/length"] == [(r.interactions, float(r.actions)) for r in records]
    steps = list(range(250, 1501, 250))
    assert scalars["train/value_updates"] == [(t, float(snaps.updates[t])) for t in steps]
    assert [s for s, _ in scalars["train/planning_ms_per_step"]] == steps
    for (_, value), t in zip(scalars["train/planning_ms_per_step"], steps, strict=True):
        assert value == pytest.approx(snaps.planning[t], rel=1e-6)
    for (t, mean), (_, exact) in zip(
        scalars["eval/mean_return"], scalars["eval/exact_return"], strict=True
    ):
        again = evaluate(TablePolicy(snaps.policies[t], 4), eval_env, episodes=20, seed=0)
        assert mean == pytest.approx(again.mean_return, rel=1e-6)
        assert exact == pytest.approx(again.exact_return, rel=1e-6)


def test_real_time_scalars_read_back(tmp_path: Path) -> None:
    # the same callback in the real-time learner: each transition carries its metrics
    rewards = [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0]
    episodes = [0, 0, 0, 0, 1, 1, 1, 2]
    agent = qorl.make_agent("q", 4, 2, seed=0)
    with TensorBoardCallback(tmp_path / "rt") as tb:
        length, total = 0, 0.0
        for step, (r, ep) in enumerate(zip(rewards, episodes, strict=True)):
            ends = step + 1 < len(episodes) and episodes[step + 1] != ep
            metrics = StepMetrics(
                step=step,
                episode=ep,
                latency=None if step in (3, 6) else 0.0005,
                backups=10 * step,
                planning=0.001,
                action=0.002,
                utilisation=0.5,
                delivery=None,
                updates=100 * step,
                reward=r,
            )
            tb.on_step(
                agent, Transition(0, 0, r, 0, ends, False, NO_INFO, step + 1, ep, 0, 0.0, metrics)
            )
            length, total = length + 1, total + r
            if ends:  # the learner reports the episode after its last step
                tb.on_episode(
                    agent, EpisodeRecord(ep, step + 1, length, total, True, False, 0, 0.0)
                )
                length, total = 0, 0.0
    scalars = _read(tmp_path / "rt")
    assert scalars["episode/return"] == [(3, 0.0), (6, 1.0)]  # the third episode is unfinished
    assert scalars["episode/length"] == [(3, 4.0), (6, 3.0)]
    assert [s for s, _ in scalars["realtime/latency_ms"]] == [0, 1, 2, 4, 5, 7]
    assert scalars["realtime/latency_ms"][0][1] == pytest.approx(0.5)
    assert scalars["train/value_updates"][-1] == (7, 700.0)


def test_missing_extra_is_one_clear_error(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "tensorboardX", None)  # makes the import fail
    with pytest.raises(
        MissingExtraError, match=r"^TensorBoard logging needs .*qorl\[tensorboard\]"
    ):
        TensorBoardCallback(tmp_path)


def test_bad_options(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="needs an eval_env"):
        TensorBoardCallback(tmp_path, eval_every=10)
    with pytest.raises(ValueError, match="log_every must be an integer >= 1"):
        TensorBoardCallback(tmp_path, log_every=0)


def test_reproduce_writes_one_event_folder_per_run(tmp_path: Path) -> None:
    import subprocess

    board = tmp_path / "tb"
    cmd = [sys.executable, "-m", "qorl", "reproduce", "--out", str(tmp_path / "out")]
    cmd += ["--runs", "2", "--methods", "q,ps+de", "--interactions", "300", "--workers", "1"]
    cmd += ["--eval-every", "100", "--eval-layouts", "2", "--no-progress"]
    done = subprocess.run(
        [*cmd, "--tensorboard", str(board)], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    folders = sorted(str(p.relative_to(board)) for p in board.glob("*/run_*"))
    assert folders == ["ps_de/run_0", "ps_de/run_1", "q/run_0", "q/run_1"]
    scalars = _read(board / "q" / "run_1")
    assert [s for s, _ in scalars["heldout/success_rate"]] == [100, 200, 300]
    assert [s for s, _ in scalars["train/value_updates"]] == [100, 200, 300]
    assert scalars["train/value_updates"][-1][1] == 300.0  # Q-learning: one per interaction


def test_cli_says_in_one_line_that_the_extra_is_missing(tmp_path: Path) -> None:
    import subprocess

    code = (
        "import sys; sys.modules['tensorboardX'] = None\n"
        "from qorl.cli import main\n"
        f"sys.exit(main(['reproduce', '--out', {str(tmp_path / 'o')!r}, '--runs', '1', "
        f"'--tensorboard', {str(tmp_path / 'tb')!r}]))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "qorl reproduce: error: TensorBoard logging needs the optional package tensorboardX: "
        "pip install 'qorl[tensorboard]'"
    )
    assert not (tmp_path / "o").exists()  # nothing written
