"""The training loop: space checks, episode accounting, callbacks, greedy evaluation."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from qorl.agents.registry import make_agent
from qorl.training import EpisodeRecord, check_discrete_env, evaluate_greedy, train


class Corridor(gym.Env[int, int]):
    """States 0..3; action 1 moves right, 0 stays; reaching 3 ends with reward 1."""

    observation_space = gym.spaces.Discrete(4)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        self.pos = 0
        return 0, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        self.pos += int(action)
        done = self.pos == 3
        return self.pos, 1.0 if done else 0.0, done, False, {}


def test_check_discrete_env() -> None:
    assert check_discrete_env(gym.make("FrozenLake-v1")) == (16, 4)
    with pytest.raises(
        ValueError, match=r"observation_space must be gymnasium.spaces.Discrete, got Box"
    ):
        check_discrete_env(gym.make("CartPole-v1"))
    env = Corridor()
    env.action_space = gym.spaces.Box(0, 1, (1,))  # type: ignore[assignment]
    with pytest.raises(ValueError, match="action_space"):
        check_discrete_env(env)
    env = Corridor()
    env.observation_space = gym.spaces.Discrete(4, start=1)
    with pytest.raises(ValueError, match="starting at 0"):
        check_discrete_env(env)


def test_train_rejects_mismatched_agent_and_bad_budgets() -> None:
    env = gym.make("FrozenLake-v1")
    with pytest.raises(ValueError, match="n_states=10"):
        train(make_agent("ps", 10, 4), env, interactions=10)
    with pytest.raises(ValueError, match="interactions"):
        train(make_agent("ps", 16, 4), env, interactions=-1)
    with pytest.raises(ValueError, match="max_updates_per_step"):
        train(make_agent("ps", 16, 4), env, interactions=5, max_updates_per_step=-3)


def test_episode_accounting_and_callbacks() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False, max_episode_steps=5)
    agent = make_agent("ps+de", 16, 4, seed=0)
    steps: list[int] = []
    seen: list[EpisodeRecord] = []
    records = train(
        agent, env, interactions=57, seed=1, on_step=steps.append, on_episode=seen.append
    )
    assert steps == list(range(1, 58))
    assert seen == records
    assert agent.steps == 57
    previous = 0
    for i, rec in enumerate(records):
        assert rec.episode == i
        assert rec.actions == rec.interactions - previous  # episodes are contiguous
        assert rec.terminated or (rec.truncated and rec.actions == 5)
        assert rec.total_reward in (0.0, 1.0)
        previous = rec.interactions
    assert records[-1].interactions <= 57
    assert records[-1].value_updates <= agent.updates
    assert all(b.wall_seconds >= a.wall_seconds for a, b in zip(records, records[1:], strict=False))


def test_budget_zero_means_no_planning_and_unfinished_episode_not_recorded() -> None:
    agent = make_agent("ps", 4, 2, seed=0)
    records = train(agent, Corridor(), interactions=2, max_updates_per_step=0, seed=0)
    assert agent.updates == 0
    assert records == []


def test_corridor_is_solved_and_value_updates_counted() -> None:
    agent = make_agent("dyna", 4, 2, seed=0)
    records = train(agent, Corridor(), interactions=200, seed=0)
    assert records and all(r.terminated and r.total_reward == 1.0 for r in records)
    # Q of moving right from 0: 3 steps to the reward, gamma = 0.95 -> 0.95^2
    assert agent.q[0, 1] == pytest.approx(0.95**2, abs=1e-3)
    assert evaluate_greedy(agent, Corridor(), [0, 1])[0].actions == 3


def test_evaluate_greedy_caps_actions() -> None:
    agent = make_agent("q", 4, 2, seed=0)  # all-zero Q: greedy picks 0 = stay forever
    results = evaluate_greedy(agent, Corridor(), [None, 3], max_actions=7)
    assert [(r.actions, r.terminated, r.truncated) for r in results] == [(7, False, True)] * 2
    with pytest.raises(ValueError, match="max_actions"):
        evaluate_greedy(agent, Corridor(), [0], max_actions=0)


def test_demo_cli_runs_and_reports_progress() -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "qorl",
            "demo",
            "--env",
            "FrozenLake-v1",
            "--interactions",
            "1500",
            "--seed",
            "0",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("qorl demo: ps+de on FrozenLake-v1 (16 states, 4 actions)")
    assert sum("interactions" in line for line in lines[1:]) == 10
    assert lines[-1] == "greedy policy: 6 actions, return 1.00, reached the end"


def test_demo_cli_bad_input_exits_2() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "qorl", "demo", "--interactions", "-4"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert out.returncode == 2
    assert out.stderr.strip() == "qorl demo: error: --interactions must be an integer >= 1, got -4"
    np.testing.assert_equal(out.stdout, "")
