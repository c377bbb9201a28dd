"""Optimism planned through the model: the planner's bonus and min_count (hand-computed
fixed points), and the rmax / mbie-eb agents (a chain reached, save/load, settings)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import qorl
import qorl.envs  # noqa: F401
from qorl.model.tabular import TabularModel
from qorl.planning.prioritized_sweeping import PrioritizedSweeping


def _loop_model() -> TabularModel:
    model = TabularModel(2, 2)
    model.update(0, 0, 1.0, 0, False)  # a self-loop paying 1
    model.update(0, 1, 0.0, 1, True)  # a pair that ends the episode, paying 0
    return model


def test_bonus_enters_every_backup_and_its_fixed_point() -> None:
    model = _loop_model()
    ps = PrioritizedSweeping(model, gamma=0.5, theta=1e-12)
    ps.set_bonus(0, 0, 0.5)
    ps.set_bonus(0, 1, 0.25)
    ps.plan()
    # Q(0,0) = 1 + 0.5 + 0.5 * Q(0,0) -> 3; Q(0,1) = 0 + 0.25 (terminal: no bootstrap)
    assert ps.q[0, 0] == pytest.approx(3.0, abs=1e-9)
    assert ps.q[0, 1] == pytest.approx(0.25, abs=1e-12)
    assert ps.bonus(0, 0) == 0.5
    ps.set_bonus(0, 0, 0.0)  # a count grew: only that pair's entry, then its promotion
    ps.promote(0, 0)
    ps.plan()
    assert ps.q[0, 0] == pytest.approx(2.0, abs=1e-9)
    with pytest.raises(ValueError, match="bonus"):
        ps.set_bonus(0, 0, -1.0)
    with pytest.raises(ValueError, match="bonus"):
        ps.set_bonus(0, 0, float("inf"))


def test_min_count_keeps_pairs_seen_too_rarely_at_their_optimistic_value() -> None:
    model = _loop_model()
    ps = PrioritizedSweeping(model, gamma=0.5, theta=1e-12, q_init=7.0)
    ps.min_count = 2
    assert ps.plan() == 0 and np.all(ps.q == 7.0)  # both pairs seen once: not backed up
    ps.set_unobserved_q(9.0)  # applies to every pair seen fewer than 2 times
    assert np.all(ps.q == 9.0)
    model.update(0, 0, 1.0, 0, False)  # (0, 0) now known
    ps.promote(0, 0)
    ps.plan()
    # Q(0,0) = 1 + 0.5 max(Q(0,0), Q(0,1) = 9) -> 1 + 4.5 = 5.5 (the unknown pair wins)
    assert ps.q[0, 0] == pytest.approx(5.5) and ps.q[0, 1] == 9.0
    with pytest.raises(ValueError, match="min_count"):
        ps.min_count = 0


def test_default_planner_has_no_bonus_and_min_count_one() -> None:
    ps = PrioritizedSweeping(_loop_model(), gamma=0.5, theta=1e-12)
    ps.plan()
    assert ps.min_count == 1 and ps.bonus(0, 0) == 0.0
    assert ps.q[0, 0] == pytest.approx(2.0, abs=1e-9)  # 1 / (1 - 0.5), the plain backup


def _run(agent: qorl.Agent, env: gym.Env, steps: int, seed: int) -> tuple[float, int]:
    state, _ = env.reset(seed=seed)
    total, first = 0.0, -1
    for t in range(steps):
        action = agent.act(state)
        nxt, reward, *_ = env.step(action)
        agent.observe(state, action, float(reward), int(nxt), False)
        agent.plan(max_updates=2000)
        total += float(reward)
        if first < 0 and nxt == env.observation_space.n - 1:
            first = t + 1
        state = int(nxt)
    return total, first


@pytest.mark.parametrize("method", ["rmax", "mbie-eb"])
def test_planned_optimism_crosses_a_reset_chain_that_ps_de_does_not(method: str) -> None:
    env = gym.make("qorl/ResetChain-v0", n_states=20, layout_seed=5)
    agent = qorl.make_agent(method, env=env, seed=0)
    total, first = _run(agent, env, 3000, seed=0)
    assert 0 < first < 3000 and total > 0
    baseline = qorl.make_agent("ps+de", env=env, seed=0)
    assert _run(baseline, env, 3000, seed=0) == (0.0, -1)


def test_optimistic_agent_settings_and_defaults() -> None:
    env = gym.make("qorl/RiverSwim-v0")
    agent = qorl.make_agent("mbie-eb", env=env, seed=0)
    assert agent.gamma == pytest.approx(0.99)  # 1 - 1/min(5000, 100)
    config = agent.get_config()
    assert config["optimism"] == "mbie-eb" and config["r_max"] == 10_000.0
    assert config["q_init"] == "auto"
    # before any reward: untried pairs at (B + beta) / (1 - gamma), B from reward_range
    beta = config["bonus_per_bound"] * 10_000.0
    assert np.allclose(agent.q, (10_000.0 + beta) / (1 - agent.gamma))
    with pytest.raises(ValueError, match="q_init must be 'auto'"):
        qorl.agents.model_based.ModelBasedAgent(6, 2, optimism="rmax", q_init=0.0)
    with pytest.raises(ValueError, match="needs planner='ps'"):
        qorl.agents.model_based.ModelBasedAgent(6, 2, optimism="rmax", planner="vi")
    with pytest.raises(ValueError, match="unknown keyword"):
        qorl.make_agent("rmax", env=env, epsilon=0.1)
    with pytest.raises(ValueError, match="optimism must be one of"):
        qorl.agents.model_based.ModelBasedAgent(2, 2, optimism="ucrl")


@pytest.mark.parametrize("method", ["rmax", "mbie-eb"])
def test_optimistic_agent_saves_loads_and_continues_exactly(method: str, tmp_path: Path) -> None:
    env = gym.make("qorl/ResetChain-v0", n_states=12, layout_seed=2)
    agent = qorl.make_agent(method, env=env, seed=3)
    _run(agent, env, 300, seed=1)
    agent.save(tmp_path / "agent.npz")
    loaded = qorl.load_agent(tmp_path / "agent.npz", env=env)
    assert loaded.get_config() == agent.get_config()
    assert np.array_equal(loaded.q, agent.q)
    env2 = gym.make("qorl/ResetChain-v0", n_states=12, layout_seed=2)
    assert _run(agent, env, 200, seed=4) == _run(loaded, env2, 200, seed=4)
    assert np.array_equal(loaded.q, agent.q)


def test_an_explicit_q_init_steers_an_auto_tau_before_any_reward() -> None:
    # before: tau stayed infinite (uniform choice) until the first non-zero reward,
    # whatever q_init was given
    agent = qorl.make_agent("ps", 3, 2, gamma=0.5, q_init=10.0, seed=0)
    assert agent.explorer.tau == pytest.approx(0.02 * 10.0)
    agent.observe(0, 0, 0.0, 1, True)  # tried once, worth 0 < the untried 10
    agent.plan()
    probs = agent.action_probabilities()[0]
    assert probs[1] > 0.999  # the untried action, not a coin flip
    assert qorl.make_agent("ps", 3, 2).explorer.tau == float("inf")  # "auto" q_init: as before
    agent.observe(0, 1, 4.0, 1, True)  # a reward sets the scale: tau follows it
    assert agent.explorer.tau == pytest.approx(0.02 * 4.0)
