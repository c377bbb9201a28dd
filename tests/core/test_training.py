"""The training loop: space checks, episode accounting, continuing loops, callbacks."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import qorl
from qorl import training
from qorl.agents.base import Agent
from qorl.agents.registry import make_agent
from qorl.training import (
    Callback,
    EpisodeRecord,
    LoopState,
    TrainingRun,
    Transition,
    check_discrete_env,
    forget_loop,
    loop_state,
    train,
)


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
    agent = make_agent("dyna", 4, 2, seed=0, gamma=0.95, q_init=0.0)
    records = train(agent, Corridor(), interactions=200, seed=0)
    assert records and all(r.terminated and r.total_reward == 1.0 for r in records)
    # Q of moving right from 0: 3 steps to the reward, gamma = 0.95 -> 0.95^2
    assert agent.q[0, 1] == pytest.approx(0.95**2, abs=1e-3)
    assert qorl.evaluate(agent, Corridor(), episodes=2).episodes[0].length == 3


class CountResets(gym.Wrapper[Any, Any, Any, Any]):
    """Counts resets and logs every step the env makes (obs, action, reward, ...)."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.resets = 0
        self.steps: list[tuple[int, int, float, int, bool, bool]] = []
        self.obs = -1

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.resets += 1
        obs, info = self.env.reset(**kwargs)
        self.obs = int(obs)
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, r, term, trunc, info = self.env.step(action)
        self.steps.append((self.obs, int(action), float(r), int(obs), bool(term), bool(trunc)))
        self.obs = int(obs)
        return obs, r, term, trunc, info


def _lake(limit: int = 8) -> CountResets:
    return CountResets(gym.make("FrozenLake-v1", is_slippery=True, max_episode_steps=limit))


def _without_wall(records: list[EpisodeRecord]) -> list[tuple[Any, ...]]:
    return [
        (r.episode, r.interactions, r.actions, r.total_reward, r.value_updates) for r in records
    ]


@pytest.mark.parametrize("method", ["q", "ps+de"])
def test_chunked_train_continues_the_same_episode(method: str) -> None:
    whole_env, chunk_env = _lake(), _lake()
    whole = make_agent(method, 16, 4, seed=3)
    chunked = make_agent(method, 16, 4, seed=3)
    records = train(whole, whole_env, interactions=500, seed=5, max_updates_per_step=50)
    pieces: list[EpisodeRecord] = []
    for _ in range(50):  # 50 calls of 10: episodes run across the calls
        pieces += train(chunked, chunk_env, interactions=10, seed=5, max_updates_per_step=50)
    assert chunk_env.steps == whole_env.steps  # the very same interactions ...
    assert chunk_env.resets == whole_env.resets == len(records) + 1  # ... and resets
    assert _without_wall(pieces) == _without_wall(records)
    np.testing.assert_array_equal(chunked.q, whole.q)
    assert any(r.actions > 1 for r in pieces) and chunked.steps == 500
    state = loop_state(chunked, chunk_env)
    assert isinstance(state, LoopState) and state.interactions == 500 and state.seed == 5
    assert state.episode == len(pieces)
    assert state.episode_actions == 500 - pieces[-1].interactions


def test_an_episode_cut_by_a_call_is_recorded_by_the_call_that_ends_it() -> None:
    env = CountResets(Corridor())
    agent = make_agent("q", 4, 2, seed=0)  # Q = 0: ties -> Boltzmann picks uniformly
    first = train(agent, env, interactions=2, seed=0)
    assert first == [] and env.resets == 1
    records: list[EpisodeRecord] = []
    while not records:
        assert env.resets == 1  # never reset before the episode ends
        records = train(agent, env, interactions=1)
    assert env.resets == 2  # the call that ended it started the next one
    assert records[0].episode == 0 and records[0].actions == records[0].interactions
    assert records[0].actions == len(env.steps) and records[0].terminated


class Recorder(Callback):
    def __init__(self, stop_after: int | None = None) -> None:
        self.transitions: list[Transition] = []
        self.records: list[EpisodeRecord] = []
        self.events: list[str] = []
        self.stop_after = stop_after
        self.agent: Agent | None = None

    def on_training_start(self, agent: Agent, env: gym.Env, state: LoopState) -> None:
        self.events.append(f"start {state.interactions}")

    def on_step(self, agent: Agent, transition: Transition) -> bool | None:
        self.agent = agent
        self.transitions.append(transition)
        return None if self.stop_after is None else transition.interaction < self.stop_after

    def on_episode(self, agent: Agent, record: EpisodeRecord) -> bool | None:
        self.records.append(record)
        return None

    def on_training_end(self, agent: Agent, state: LoopState) -> None:
        self.events.append(f"end {state.interactions}")


def test_callbacks_see_every_transition() -> None:
    env = _lake()
    agent = make_agent("ps", 16, 4, seed=1)
    rec = Recorder()
    steps: list[int] = []
    records = train(agent, env, interactions=300, seed=2, callbacks=[rec], on_step=steps.append)
    records += train(agent, env, interactions=100, callbacks=rec)
    assert rec.agent is agent and rec.events == ["start 0", "end 300", "start 300", "end 400"]
    seen = [
        (t.state, t.action, t.reward, t.next_state, t.terminated, t.truncated)
        for t in rec.transitions
    ]
    assert seen == env.steps  # exactly what the env did, in order
    assert [t.interaction for t in rec.transitions] == list(range(1, 401))
    assert steps == list(range(1, 301))
    assert rec.records == records
    for record in records:  # episode index and rewards agree with the episode records
        mine = [t for t in rec.transitions if t.episode == record.episode]
        assert len(mine) == record.actions and mine[-1].interaction == record.interactions
        assert sum(t.reward for t in mine) == record.total_reward
        assert mine[-1].terminated == record.terminated
    assert sum(t.value_updates for t in rec.transitions) == agent.updates
    assert all(t.planning_seconds >= 0 for t in rec.transitions)
    assert all("prob" in t.info for t in rec.transitions)  # FrozenLake's info


def test_a_callback_can_stop_training_and_the_loop_continues() -> None:
    env = _lake()
    agent = make_agent("q", 16, 4, seed=1)
    rec = Recorder(stop_after=37)
    train(agent, env, interactions=1000, seed=0, callbacks=rec)
    assert len(rec.transitions) == 37 and agent.steps == 37
    train(agent, env, interactions=3)
    assert loop_state(agent, env).interactions == 40  # type: ignore[union-attr]


def test_wall_seconds_leave_out_callback_time(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = [0.0]

    class FakeTime:
        @staticmethod
        def perf_counter() -> float:
            clock[0] += 0.001  # every reading of the clock: 1 ms
            return clock[0]

    class Slow(Callback):
        def on_step(self, agent: Agent, transition: Transition) -> bool | None:
            clock[0] += 100.0  # a callback that takes 100 s
            return None

        def on_episode(self, agent: Agent, record: EpisodeRecord) -> bool | None:
            clock[0] += 1000.0
            return None

    monkeypatch.setattr(training, "time", FakeTime)
    agent = make_agent("q", 4, 2, seed=0)
    slow_steps: list[int] = []
    records = train(
        agent,
        Corridor(),
        interactions=60,
        seed=0,
        callbacks=Slow(),
        on_step=lambda t: slow_steps.append(t) or clock.__setitem__(0, clock[0] + 10.0),
    )
    assert records and clock[0] > 60 * 110
    # without callbacks each interaction reads the clock a few times, 1 ms each
    for record in records:
        assert 0 < record.wall_seconds < 0.01 * record.interactions
    assert loop_state(agent, Corridor()) is None


def test_new_loops_reset_and_seeds_are_checked() -> None:
    env = CountResets(Corridor())  # 2 interactions from a reset cannot end an episode
    agent = make_agent("q", 4, 2, seed=1)
    train(agent, env, interactions=2, seed=0)
    with pytest.raises(ValueError, match="started with seed 0 .* reset=True .* seed 1"):
        train(agent, env, interactions=2, seed=1)
    assert env.resets == 1
    train(agent, env, interactions=2, seed=1, reset=True)
    assert env.resets == 2 and loop_state(agent, env).seed == 1  # type: ignore[union-attr]
    other = make_agent("q", 4, 2, seed=1)
    train(other, env, interactions=2)  # another agent: its own, new loop
    assert env.resets == 3 and loop_state(agent, env) is None
    forget_loop(env)
    train(other, env, interactions=2)
    assert env.resets == 4


def test_outside_use_of_the_env_is_refused() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    agent = make_agent("q", 16, 4, seed=1)
    train(agent, env, interactions=5, seed=0)
    qorl.evaluate(agent, env, episodes=1)
    with pytest.raises(ValueError, match="stepped or reset outside train"):
        train(agent, env, interactions=5)
    env.reset()  # an unseeded reset advances the env's generator
    with pytest.raises(ValueError, match="outside train"):
        train(agent, env, interactions=5)
    assert len(train(agent, env, interactions=200, reset=True)) > 0


def test_an_exception_drops_the_loop() -> None:
    class Boom(Callback):
        def on_step(self, agent: Agent, transition: Transition) -> bool | None:
            if transition.interaction == 3:
                raise RuntimeError("boom")
            return None

    env = CountResets(Corridor())
    agent = make_agent("q", 4, 2, seed=1)
    with pytest.raises(RuntimeError):
        train(agent, env, interactions=10, seed=0, callbacks=Boom())
    assert loop_state(agent, env) is None
    train(agent, env, interactions=1, seed=0)
    assert env.resets == 2


def test_bad_callbacks_and_flags() -> None:
    env = _lake()
    agent = make_agent("q", 16, 4, seed=1)
    with pytest.raises(ValueError, match="Callback instances, got builtin_function"):
        train(agent, env, interactions=1, callbacks=[print])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="reset must be a bool"):
        train(agent, env, interactions=1, reset=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        train(agent, env, interactions=1, seed=-2)
    assert train(agent, env, interactions=0) == [] and env.resets == 0


def test_a_run_held_by_the_caller_continues_and_agents_keep_their_own_runs() -> None:
    whole_env, env = _lake(), _lake()
    whole = make_agent("ps+de", 16, 4, seed=3)
    records = train(whole, whole_env, interactions=300, seed=5, max_updates_per_step=50)
    run = TrainingRun(make_agent("ps+de", 16, 4, seed=3), env, seed=5)
    assert run.state is None
    pieces: list[EpisodeRecord] = []
    for _ in range(3):
        pieces += run.train(100, max_updates_per_step=50)
    assert env.steps == whole_env.steps and _without_wall(pieces) == _without_wall(records)
    assert run.state is not None and run.state.interactions == 300 and run.state.seed == 5
    # another agent's run on the same env leaves this run's state alone, and this run
    # then refuses to continue an episode the env no longer holds
    before = run.state
    other = TrainingRun(make_agent("q", 16, 4, seed=0), env, seed=1)
    other.train(10)
    assert run.state == before and other.state is not None and other.state.interactions == 10
    with pytest.raises(ValueError, match="outside train"):
        run.train(10)
    assert run.state == before
    resets = env.resets
    ended = run.train(10, reset=True)
    assert env.resets == resets + 1 + len(ended) and run.state.interactions == 10
    with pytest.raises(ValueError, match="outside train"):
        other.train(1)


def test_train_keeps_the_run_on_the_agent() -> None:
    env = _lake()
    first, second = make_agent("q", 16, 4, seed=1), make_agent("q", 16, 4, seed=1)
    train(first, env, interactions=5, seed=0)
    assert loop_state(first, env) is not None and loop_state(second, env) is None
    assert vars(training).keys().isdisjoint({"_LOOPS"})  # no table of loops in the module
    import copy

    twin = copy.deepcopy(first)  # a copy of the agent has no run: it starts anew
    assert loop_state(twin, env) is None


def test_the_loop_callbacks_work_in_the_simulated_loop(
    tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    from qorl.loop.callbacks import MetricsLog, ProgressDisplay, RunSummary

    env = _lake()
    agent = make_agent("ps", 16, 4, seed=1)
    summary, display = RunSummary(), ProgressDisplay("lines", total=250, prefix="[train]")
    with MetricsLog(tmp_path) as metrics:
        records = train(agent, env, interactions=250, seed=2, callbacks=[summary, metrics, display])
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [x["interaction"] for x in lines] == list(range(1, 251))
    assert [(x["state"], x["action"], x["next_state"]) for x in lines] == [
        (s, a, s2) for s, a, _, s2, _, _ in env.steps
    ]
    assert summary.interactions == summary.total_interactions == 250
    assert summary.episodes == len(records) and summary.action_backups == agent.updates
    assert summary.targets == sum(r.total_reward > 0 for r in records)
    assert summary.latency.count == 0  # no robot, no decision latency
    err = capsys.readouterr().err.splitlines()
    assert [line.split(" ep ")[0] for line in err] == ["[train] step 100", "[train] step 200"]
