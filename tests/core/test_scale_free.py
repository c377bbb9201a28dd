"""The scale-free ("auto") settings of the agents: qorl.agents.scale_free."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import qorl
from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.q_learning import QLearningAgent
from qorl.agents.registry import gamma_for, time_limit
from qorl.agents.scale_free import RewardScale, moved
from qorl.training import train

METHODS = ("q", "dyna", "ps", "ps+de")


def _lake(factor: float) -> gym.Env:  # type: ignore[type-arg]
    """FrozenLake 4x4 with every reward r replaced by factor * (r - 0.01)."""
    env = gym.make("FrozenLake-v1")
    return gym.wrappers.TransformReward(env, lambda r: factor * (float(r) - 0.01))


def _trained(method: str, factor: float) -> qorl.Agent:
    env = _lake(factor)
    agent = qorl.make_agent(method, env=env, seed=3)
    train(agent, env, interactions=1500, seed=3)
    return agent


@pytest.mark.parametrize("method", METHODS)
def test_multiplying_every_reward_changes_no_choice(method: str) -> None:
    """S, tau, epsilon, theta and the optimism scale with the rewards, so the agent
    does the same thing in any reward unit (only float rounding differs)."""
    unit, scaled = _trained(method, 1.0), _trained(method, 250.0)
    assert unit.steps == scaled.steps == 1500
    np.testing.assert_array_equal(unit.greedy_policy(), scaled.greedy_policy())
    np.testing.assert_allclose(scaled.q, 250.0 * unit.q, rtol=1e-6, atol=1e-9)
    assert isinstance(unit, (QLearningAgent, ModelBasedAgent))
    assert isinstance(scaled, (QLearningAgent, ModelBasedAgent))
    assert scaled.reward_scale.scale == pytest.approx(250.0 * unit.reward_scale.scale)
    # the paper's absolute temperature has no such invariance: in the unit of 250 it is
    # greedy on differences the unit-1 agent explores between
    assert qorl.boltzmann_probabilities(np.array([0.0, -0.25 * 250]), 0.02)[1] == 0.0


def test_before_any_non_zero_reward_every_action_is_equally_likely() -> None:
    agent = qorl.make_agent("ps+de", n_states=3, n_actions=4, seed=0)
    agent.observe(0, 1, 0.0, 2, False)
    agent.plan()
    np.testing.assert_allclose(agent.action_probabilities(), 0.25)
    assert isinstance(agent, ModelBasedAgent) and agent.planner.theta == 0.0


def test_the_settings_follow_the_reward_range() -> None:
    agent = qorl.make_agent("ps+de", n_states=3, n_actions=2, seed=0)
    assert isinstance(agent, ModelBasedAgent)
    agent.observe(0, 0, -2.0, 1, False)
    agent.observe(1, 0, 3.0, 2, True)
    scale = agent.reward_scale
    assert (scale.low, scale.high, scale.scale, scale.mean) == (-2.0, 3.0, 5.0, 0.5)
    assert agent.explorer.get_config() == {
        "tau": pytest.approx(qorl.exploration.TAU_PER_SCALE * 5.0),
        "epsilon": pytest.approx(qorl.exploration.EPSILON_PER_SCALE * 5.0),
        "nu": 0.1,
    }
    assert agent.planner.theta == pytest.approx(qorl.planning.THETA_PER_SCALE * 5.0)
    q = qorl.make_agent("q", n_states=3, n_actions=2, seed=0)
    q.observe(0, 0, 4.0, 1, False)
    assert q.get_config()["tau"] == "auto"
    assert isinstance(q, QLearningAgent) and q.explorer.get_config()["tau"] == pytest.approx(0.02)


def test_untried_pairs_are_worth_the_best_reward_or_the_mean_forever() -> None:
    agent = qorl.make_agent("dyna", n_states=4, n_actions=2, seed=0, gamma=0.9)
    agent.observe(0, 0, 1.0, 1, False)  # R_hi = 1, mean 1: 1 / (1 - 0.9) = 10
    agent.plan()
    assert agent.q[2, 0] == agent.q[3, 1] == pytest.approx(10.0)
    # Q(0, 0) = 1 + 0.9 * max Q(1, .) = 1 + 0.9 * 10 (both actions of 1 untried)
    assert agent.q[0, 0] == pytest.approx(10.0)
    agent.observe(1, 0, -1.0, 2, False)  # mean 0: the best single reward, 1
    agent.plan()
    assert agent.q[3, 0] == pytest.approx(1.0)
    # nothing else changed: Q(1, 0) = -1 + 0.9 * 1
    assert agent.q[1, 0] == pytest.approx(-0.1)
    # Q-learning: the same value for the pairs it has never updated; its first update of
    # a pair replaces the optimistic value (the unbiased step is 1)
    q = qorl.make_agent("q", n_states=4, n_actions=2, seed=0, gamma=0.9)
    q.observe(0, 0, 1.0, 1, False)
    assert q.q[3, 1] == q.q[1, 0] == pytest.approx(10.0)
    assert q.q[0, 0] == pytest.approx(1.0 + 0.9 * 10.0)
    q.observe(1, 0, -1.0, 2, False)  # mean 0: untried pairs at 1, (1, 0) = -1 + 0.9 * 1
    assert q.q[3, 1] == q.q[2, 0] == pytest.approx(1.0)
    assert q.q[1, 0] == pytest.approx(-0.1)
    assert q.q[0, 0] == pytest.approx(10.0)  # updated: not reset
    # with the paper's constant step and Q = 0 it is not optimistic
    paper = qorl.make_agent("q", n_states=4, n_actions=2, alpha_schedule="constant", q_init=0.0)
    paper.observe(0, 0, 1.0, 1, False)
    assert paper.q[3, 1] == 0.0


def test_optimism_is_re_applied_only_when_it_moves_by_more_than_ten_percent() -> None:
    assert moved(1.2, 1.0) and moved(0.0, 1.0) and moved(1.0, 0.0)
    assert not moved(1.05, 1.0) and not moved(0.95, 1.0) and not moved(0.0, 0.0)
    agent = qorl.make_agent("ps", n_states=5, n_actions=2, seed=0, gamma=0.5)
    agent.observe(0, 0, 1.0, 1, False)  # value max(1, 1 / 0.5) = 2
    agent.plan()
    assert agent.q[4, 0] == pytest.approx(2.0)
    agent.observe(0, 1, 1.05, 1, False)  # R_hi grew: re-applied, mean 1.025 / 0.5 = 2.05
    agent.plan()
    assert agent.q[4, 0] == pytest.approx(2.05)
    agent.observe(1, 0, 0.9, 2, False)  # mean 0.983 -> 1.967: within 10%, kept
    agent.plan()
    assert agent.q[4, 0] == pytest.approx(2.05)


def test_q_learning_re_applies_its_optimism_at_every_change() -> None:
    q = qorl.make_agent("q", n_states=5, n_actions=2, seed=0, gamma=0.5)
    q.observe(0, 0, 1.0, 1, False)  # value max(1, 1 / 0.5) = 2
    assert q.q[4, 0] == pytest.approx(2.0)
    q.observe(1, 0, 0.9, 2, False)  # mean 0.95 -> 1.9: within 10%, re-applied all the same
    assert q.q[4, 0] == pytest.approx(1.9)
    assert q.q[0, 0] == pytest.approx(1.0 + 0.5 * 2.0)  # updated pairs keep their value
    # a shaped Q-learner: untried pairs at max(v, Phi(s)) - Phi(s), as the model-based
    phi = np.array([0.0, 5.0, 0.5, 0.0, 0.0])
    shaped = QLearningAgent(5, 2, gamma=0.5, potential=phi, seed=0)
    shaped.observe(0, 0, 1.0, 3, False)  # v = 2
    np.testing.assert_allclose(shaped.q[1:, 1], [0.0, 1.5, 2.0, 2.0])


def test_with_a_potential_an_untried_pair_is_worth_at_least_phi() -> None:
    phi = np.array([0.0, 5.0, 0.5, 0.0])
    agent = qorl.make_agent("ps+de+tr", n_states=4, n_actions=2, seed=0, gamma=0.9, potential=phi)
    # shaped Q = untransformed Q - Phi(s); untried: max(v, Phi(s)) - Phi(s), v = 0 at first
    assert (agent.q == 0.0).all()
    agent.observe(0, 0, 1.0, 3, False)  # v = 10
    agent.plan()
    np.testing.assert_allclose(agent.q[1:, 1], [5.0, 9.5, 10.0])


def test_extreme_rewards_keep_the_optimism_within_the_accepted_bound() -> None:
    agent = qorl.make_agent("ps", n_states=2, n_actions=2, seed=0)
    agent.observe(0, 0, 1e99, 1, False)  # 1e99 / (1 - 0.99) = 1e101 is capped at 1e100
    agent.plan()
    assert agent.q[1, 0] == qorl._validation.MAX_ABS_REWARD
    assert np.isfinite(agent.q).all()


def test_an_auto_agent_saved_and_loaded_continues_exactly(tmp_path: Path) -> None:
    env = _lake(3.0)
    for method in METHODS:
        agent = qorl.make_agent(method, env=env, seed=5)
        train(agent, env, interactions=300, seed=5)
        agent.save(tmp_path / "a.qorl")
        loaded = qorl.load_agent(tmp_path / "a.qorl")
        assert loaded.get_config() == agent.get_config()
        assert isinstance(loaded, (QLearningAgent, ModelBasedAgent))
        assert isinstance(agent, (QLearningAgent, ModelBasedAgent))
        assert loaded.reward_scale.state().tolist() == agent.reward_scale.state().tolist()
        assert loaded.explorer.get_config() == agent.explorer.get_config()
        for a in (agent, loaded):
            train(a, _lake(3.0), interactions=200, seed=6)
        np.testing.assert_array_equal(loaded.q, agent.q)
        assert loaded.steps == agent.steps


def test_reward_scale_state_is_checked() -> None:
    scale = RewardScale()
    for bad in ([1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.5], [0.0, 0.0]):
        with pytest.raises(ValueError, match="reward-scale state"):
            scale.load(np.array(bad))


def test_gamma_follows_the_time_limit() -> None:
    lake8 = gym.make("FrozenLake8x8-v1")
    assert time_limit(lake8) == 200 and gamma_for(lake8) == pytest.approx(0.995)
    assert qorl.make_agent("ps", env=lake8).gamma == pytest.approx(0.995)
    cliff = gym.make("CliffWalking-v1")  # registered without a limit
    assert time_limit(cliff) is None and gamma_for(cliff) == qorl._validation.DEFAULT_GAMMA
    wrapped = gym.wrappers.TimeLimit(cliff.unwrapped, 40)
    assert time_limit(wrapped) == 40 and gamma_for(wrapped) == pytest.approx(0.975)
    assert qorl.make_agent("ps", 4, 2).gamma == 0.99  # no env: the horizon is unknown
    assert qorl.make_agent("ps", env=lake8, gamma=0.95).gamma == 0.95


@pytest.mark.parametrize(
    ("keyword", "value", "needle"),
    [
        ("gamma", "soon", "gamma must be a number in [0, 1] or 'auto', got 'soon'"),
        ("tau", "hot", "tau must be a number or 'auto', got 'hot'"),
        ("theta", "AUTO", "theta must be a number or 'auto', got 'AUTO'"),
        ("epsilon", "x", "epsilon must be a number or 'auto', got 'x'"),
        ("q_init", "optimistic", "q_init must be a number, an array or 'auto'"),
    ],
)
def test_a_wrong_string_is_a_one_line_error(keyword: str, value: str, needle: str) -> None:
    with pytest.raises(ValueError) as err:
        qorl.make_agent("ps+de", 4, 2, **{keyword: value})
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_the_doc_of_the_design_names_the_constants() -> None:
    doc = (Path(__file__).parents[2] / "docs" / "defaults.md").read_text()
    for shown, value in (
        ("0.02 S", qorl.exploration.TAU_PER_SCALE),
        ("0.005 S", qorl.agents.scale_free.Q_LEARNING_TAU_PER_SCALE),
        ("0.04 S", qorl.exploration.EPSILON_PER_SCALE),
        ("0.05 S", qorl.agents.scale_free.Q_LEARNING_EPSILON_PER_SCALE),
        ("1e-4 S", qorl.planning.THETA_PER_SCALE),
    ):
        assert shown in doc and math.isclose(float(shown.split()[0]), value), shown


@pytest.mark.parametrize("method", ["q", "ps+de"])
def test_the_bonus_factor_is_a_setting_saved_with_the_agent(method: str, tmp_path: Path) -> None:
    default = (
        qorl.agents.scale_free.Q_LEARNING_EPSILON_PER_SCALE
        if method == "q"
        else qorl.exploration.EPSILON_PER_SCALE
    )
    for factor in (None, 0.3):
        extra = {} if factor is None else {"epsilon_per_scale": factor}
        agent = qorl.make_agent(method, n_states=3, n_actions=2, seed=0, **extra)
        agent.observe(0, 0, -2.0, 1, False)
        agent.observe(1, 0, 3.0, 2, True)  # S = 5
        used = default if factor is None else factor
        assert agent.explorer.get_config()["epsilon"] == pytest.approx(used * 5.0)
        assert agent.get_config()["epsilon_per_scale"] == used
        agent.save(tmp_path / "a.qorl")
        loaded = qorl.load_agent(tmp_path / "a.qorl")
        assert loaded.get_config() == agent.get_config()
        assert loaded.explorer.get_config() == agent.explorer.get_config()


def test_the_bonus_factor_is_left_out_where_it_does_nothing() -> None:
    assert "epsilon_per_scale" not in qorl.make_agent("ps", 3, 2).get_config()
    assert "epsilon_per_scale" not in qorl.make_agent("ps+de", 3, 2, epsilon=0.1).get_config()
    boltzmann = qorl.make_agent("q", 3, 2, exploration="boltzmann")
    assert "epsilon_per_scale" not in boltzmann.get_config()


@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf"), "auto"])
def test_a_bad_bonus_factor_is_a_one_line_error(value: object) -> None:
    with pytest.raises(ValueError, match="epsilon_per_scale") as err:
        qorl.make_agent("ps+de", 3, 2, epsilon_per_scale=value)
    assert "\n" not in str(err.value)
