"""The actor-critic with eligibility traces (qorl.agents.actor_critic)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import qorl.envs  # noqa: F401  (registers the envs)
from qorl.agents.actor_critic import ActorCriticAgent
from qorl.agents.persistence import load_agent
from qorl.agents.registry import make_agent
from qorl.envs.pomdp import CheeseMazeEnv
from qorl.training import train


def test_two_steps_of_the_traces_by_hand() -> None:
    """gamma 0.5, lambda 0.5 (decay 0.25), alpha 0.5, beta 1, two actions, V = 0, h = 0.

    Step 1 in state 0, action 1, r = 1 (S becomes 1): delta = 1 + 0.5*0 - 0 = 1;
    e = [1, 0, 0]; V = [0.5, 0, 0]; z[0] = [-0.5, 0.5]; h[0] = [-0.5, 0.5].
    Step 2 in state 1, action 0, r = 0, s' = 2: delta = 0 + 0.5*V(2) - V(1) = 0: nothing
    moves, the traces decay: e = [0.25, 1, 0], z[0] = [-0.125, 0.125], z[1] = [0.5, -0.5].
    Step 3 in state 2, action 0, r = -1 (S = 2), terminal: delta = -1 - V(2) = -1;
    e = [0.0625, 0.25, 1]; V += 0.5 * -1 * e; z = 0.25 z + score(2, 0), h += 1 * -1/2 * z.
    """
    agent = ActorCriticAgent(3, 2, gamma=0.5, lam=0.5, alpha=0.5, beta=1.0, prior=False, seed=0)
    agent.record_action(0, 1)
    agent.observe(0, 1, 1.0, 1, False)
    np.testing.assert_allclose(agent.values, [0.5, 0.0, 0.0])
    np.testing.assert_allclose(agent.q, [[-0.5, 0.5], [0.0, 0.0], [0.0, 0.0]])
    agent.record_action(1, 0)
    agent.observe(1, 0, 0.0, 2, False)
    np.testing.assert_allclose(agent.q, [[-0.5, 0.5], [0.0, 0.0], [0.0, 0.0]])
    z = agent.state_dict()["actor_trace"]
    np.testing.assert_allclose(z, [[-0.125, 0.125], [0.5, -0.5], [0.0, 0.0]])
    np.testing.assert_allclose(agent.state_dict()["critic_trace"], [0.25, 1.0, 0.0])
    agent.record_action(2, 0)
    agent.observe(2, 0, -1.0, 0, True)
    e = np.array([0.0625, 0.25, 1.0])
    np.testing.assert_allclose(agent.values, [0.5, 0.0, 0.0] - 0.5 * e)
    z = 0.25 * np.array([[-0.125, 0.125], [0.5, -0.5], [0.0, 0.0]]) + [[0, 0], [0, 0], [0.5, -0.5]]
    np.testing.assert_allclose(agent.q, np.array([[-0.5, 0.5], [0, 0], [0, 0]]) - 0.5 * z)
    # the episode ended: both traces are cleared
    assert not agent.state_dict()["actor_trace"].any()
    assert not agent.state_dict()["critic_trace"].any()


def test_the_model_prior_adds_planned_values_at_its_temperature() -> None:
    """One experience (0, 1, r = 1, terminal): the model's Q(0, 1) = 1 after planning,
    S = 1, so the logits of state 0 are h(0) + Q_E(0) / (0.05 * 1), with the directed
    bonus 0.02 * sqrt(m / n) of one step: m = 1 for both actions, n = nu = 0.1 for the
    untried action 0 and 1 for action 1; h moved by the actor's step
    beta * delta / S * score (delta = 1), the score taken under the logits of the update
    (Q still 0 there, the bonus already in: S = 1 once the reward is seen)."""
    agent = ActorCriticAgent(2, 2, beta=1.0, prior_tau=0.05, prior_epsilon=0.02, seed=0)
    agent.record_action(0, 1)
    agent.observe(0, 1, 1.0, 1, True)
    assert agent.plan(max_updates=10) >= 1
    h = np.asarray(agent.preferences)
    bonus = 0.02 * np.sqrt([1 / 0.1, 1.0])
    p_then = np.exp(bonus / 0.05) / np.exp(bonus / 0.05).sum()
    np.testing.assert_allclose(h[0], np.array([0.0, 1.0]) - p_then)
    np.testing.assert_allclose(agent.q[0], np.array([0.0, 1.0]) + 0.05 * h[0])
    logits = h[0] + (np.array([0.0, 1.0]) + bonus) / 0.05
    p = agent.action_probabilities()[0]
    np.testing.assert_allclose(p, np.exp(logits) / np.exp(logits).sum())
    assert agent.greedy_action(0) == 1
    without = ActorCriticAgent(2, 2, beta=1.0, prior=False, seed=0)
    without.observe(0, 1, 1.0, 1, True)
    assert without.plan(max_updates=10) == 0
    np.testing.assert_allclose(without.q[0], [-0.5, 0.5])


def test_a_new_episode_after_a_truncation_clears_the_traces() -> None:
    agent = ActorCriticAgent(4, 2, seed=0)
    agent.record_action(0, 0)
    agent.observe(0, 0, 1.0, 1, False)
    assert agent.state_dict()["critic_trace"].any()
    agent.record_action(1, 0)  # the episode goes on in the observed next state
    assert agent.state_dict()["critic_trace"].any()
    agent.observe(1, 0, 0.0, 2, False)
    agent.record_action(3, 0)  # not the last next state (2): a new episode
    assert not agent.state_dict()["critic_trace"].any()
    assert not agent.state_dict()["actor_trace"].any()


def test_behaviour_policy_is_the_softmax_of_the_preferences() -> None:
    agent = ActorCriticAgent(2, 3, beta=1.0, prior=False, seed=0)
    agent.observe(0, 2, 1.0, 1, True)
    p = agent.action_probabilities()
    h = np.asarray(agent.q)
    np.testing.assert_allclose(p, np.exp(h) / np.exp(h).sum(axis=1, keepdims=True))
    assert agent.greedy_action(0) == 2
    assert list(agent.greedy_policy()) == [2, 0]


@pytest.mark.parametrize(("critic", "prior"), [("td", True), ("td", False), ("model", False)])
def test_same_seed_same_run(critic: str, prior: bool) -> None:
    def run() -> tuple[np.ndarray, int]:
        env = gym.make("qorl/CheeseMaze-v0")
        agent = make_agent("ac-lambda", env=env, gamma=0.95, seed=3, critic=critic, prior=prior)
        train(agent, env, interactions=1500, seed=7)
        return np.asarray(agent.q).copy(), agent.updates

    (q1, u1), (q2, u2) = run(), run()
    assert np.array_equal(q1, q2)
    assert u1 == u2 > 0


@pytest.mark.parametrize(("critic", "prior"), [("td", True), ("td", False), ("model", True)])
def test_save_and_load_continue_exactly(critic: str, prior: bool, tmp_path) -> None:
    env = gym.make("qorl/CheeseMaze-v0")
    agent = make_agent(
        "ac-lambda", env=env, gamma=0.95, seed=1, critic=critic, prior=prior, beta=0.5
    )
    train(agent, env, interactions=777, seed=2)  # stops inside an episode: live traces
    path = tmp_path / "agent.npz"
    agent.save(path)
    loaded = load_agent(path, env=env)
    assert isinstance(loaded, ActorCriticAgent)
    assert loaded.get_config() == agent.get_config()
    for key, value in agent.state_dict().items():
        assert np.array_equal(value, loaded.state_dict()[key]), key
    env_a, env_b = gym.make("qorl/CheeseMaze-v0"), gym.make("qorl/CheeseMaze-v0")
    train(agent, env_a, interactions=500, seed=9)
    train(loaded, env_b, interactions=500, seed=9)
    assert np.array_equal(np.asarray(agent.q), np.asarray(loaded.q))
    assert np.array_equal(agent.values, loaded.values)
    assert agent.updates == loaded.updates


def test_a_state_that_does_not_fit_is_refused_and_changes_nothing() -> None:
    agent = ActorCriticAgent(3, 2, seed=0)
    agent.observe(0, 1, 1.0, 1, False)
    before = agent.state_dict()
    bad = dict(before)
    bad["preferences"] = np.zeros((2, 2))
    with pytest.raises(ValueError, match="wrong shapes"):
        agent.load_state_dict(bad)
    with pytest.raises(ValueError, match="lacks"):
        agent.load_state_dict({k: v for k, v in before.items() if k != "values"})
    for key, value in before.items():
        assert np.array_equal(value, agent.state_dict()[key])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lam": 1.5}, "lam"),
        ({"alpha": 0.0}, "alpha"),
        ({"beta": -1.0}, "beta"),
        ({"critic": "mc"}, "critic"),
        ({"prior_tau": 0.0}, "prior_tau"),
        ({"prior": "yes"}, "prior"),
    ],
)
def test_bad_settings_get_one_line(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ActorCriticAgent(3, 2, **kwargs)


def test_it_learns_a_stochastic_policy_near_the_best_memoryless_one() -> None:
    """The cheese maze: every deterministic memoryless policy is worth at most 0.371
    (exhaustively, bench/pomdp.py); the best stochastic one found there 0.7228.
    After 20,000 interactions the learned behaviour policy beats every deterministic
    one, on 3 seeds."""
    model = CheeseMazeEnv()
    for seed in range(3):
        env = gym.make("qorl/CheeseMaze-v0")
        agent = make_agent("ac-lambda", env=env, gamma=0.95, seed=seed)
        train(agent, env, interactions=20_000, seed=100 + seed)
        assert model.policy_value(agent.action_probabilities()) > 0.45
