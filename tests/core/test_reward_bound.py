"""One bound on |reward|, MAX_ABS_REWARD, checked where experiences enter: a reward that
would make Q non-finite (1e308) is refused by every method and by the model, ordinary
rewards pass, and rewards at the bound keep Q finite."""

from __future__ import annotations

import numpy as np
import pytest

from qorl._validation import MAX_ABS_REWARD, check_reward
from qorl.agents.base import Agent
from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.registry import METHODS, make_agent
from qorl.model.tabular import TabularModel

HUGE = [1e308, -1e308, np.float64(1e308), 2 * MAX_ABS_REWARD, float("inf"), float("nan")]
ORDINARY = [-1.0, 0.0, 0.5, 100, np.float32(-3.5), 1e6, MAX_ABS_REWARD, -MAX_ABS_REWARD]


def _agent(method: str, **kwargs: object) -> Agent:
    potential = np.linspace(-2.0, 2.0, 6) if method == "ps+de+tr" else None
    return make_agent(method, 6, 2, seed=0, potential=potential, **kwargs)


def test_the_bound_is_one_named_constant() -> None:
    assert MAX_ABS_REWARD == 1e100
    assert check_reward(MAX_ABS_REWARD) == MAX_ABS_REWARD
    with pytest.raises(
        ValueError, match=r"reward must be a finite number with \|reward\| <= 1e\+100"
    ):
        check_reward(1e308)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_refuses_a_reward_beyond_the_bound(method: str) -> None:
    agent = _agent(method)
    agent.observe(0, agent.act(0), 1.0, 1, False)
    agent.plan()
    before = agent.state_dict()
    for reward in HUGE:
        with pytest.raises(ValueError, match=r"reward .*got"):
            agent.observe(1, agent.act(1), reward, 2, False)
    after = agent.state_dict()
    for key in ("q", "planner.q", "model.sa_reward_sum", "model.edge_reward_sum"):
        if key in before:
            np.testing.assert_array_equal(after[key], before[key], err_msg=key)


@pytest.mark.parametrize("method", METHODS)
def test_ordinary_rewards_pass(method: str) -> None:
    agent = _agent(method)
    for k, reward in enumerate(ORDINARY):
        s = k % 6
        agent.observe(s, agent.act(s), reward, (s + 1) % 6, k % 3 == 2)
    agent.plan(max_updates=10_000)
    assert np.isfinite(agent.q).all()


@pytest.mark.parametrize("method", METHODS)
def test_rewards_at_the_bound_keep_q_finite(method: str) -> None:
    """The worst case the bound admits: every reward and the initial Q at +-MAX_ABS_REWARD,
    gamma close to 1, a cycle of states, many backups (issue case: 20 observations of
    1e308 made Q inf or NaN)."""
    agent = _agent(method, gamma=0.9999, q_init=MAX_ABS_REWARD)
    rng = np.random.default_rng(0)
    for _ in range(200):
        s = int(rng.integers(6))
        reward = MAX_ABS_REWARD * float(rng.choice([-1.0, 1.0]))
        agent.observe(s, agent.act(s), reward, int(rng.integers(6)), False)
        agent.plan(max_updates=2000)
    assert np.isfinite(agent.q).all()
    if isinstance(agent, ModelBasedAgent):
        assert agent.updates > 10_000


def test_the_model_refuses_it_too() -> None:
    model = TabularModel(3, 2)
    with pytest.raises(ValueError, match=r"reward .*got 1e\+308"):
        model.update(0, 0, 1e308, 1, False)
    with pytest.raises(ValueError, match=r"reward must lie within .*got reward\[1\] = 1e\+308"):
        model.update_batch([0, 1], [0, 0], [0.0, 1e308], [1, 2], [False, False])
    assert model.n_experiences == 0
    model.update(0, 0, -MAX_ABS_REWARD, 1, False)
    assert model.n_experiences == 1


def test_potentials_and_initial_values_are_bounded_alike() -> None:
    with pytest.raises(ValueError, match=r"potential must lie within .*potential\[2\] = 1e\+300"):
        make_agent("ps+de+tr", 3, 2, potential=np.array([0.0, 1.0, 1e300]))
    with pytest.raises(ValueError, match=r"q_init must lie within"):
        make_agent("ps", 3, 2, q_init=-1e200)
