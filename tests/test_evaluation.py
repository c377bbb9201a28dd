"""qorl.evaluate, policy snapshots of agents, and the exploration strategies' probabilities."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import qorl
from qorl.envs.cupfinder import potential_table
from qorl.evaluation import (
    GAMMA_GRID,
    TablePolicy,
    best_stationary_return,
    discounted_optimal_policy,
    evaluate,
    exact_return,
    finite_horizon_optimum,
    model_arrays,
)
from qorl.exploration.boltzmann import BoltzmannExploration
from qorl.exploration.directed import DirectedExploration
from qorl.exploration.epsilon_greedy import EpsilonGreedy
from qorl.training import train

# FrozenLake 4x4: the shortest safe path from the start (0) to the goal (15) without
# slipping: down, down, right, right, down, right (actions: 0 left, 1 down, 2 right, 3 up).
_SAFE_PATH = {0: 1, 4: 1, 8: 2, 9: 2, 10: 1, 14: 2}


def _path_table() -> np.ndarray:
    table = np.zeros(16, dtype=np.int64)
    for s, a in _SAFE_PATH.items():
        table[s] = a
    return table


# ------------------------------------------------------------ exploration tables
def _empirical(explorer: object, q: np.ndarray, state: int, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    counts = np.zeros(q.shape[1])
    for _ in range(n):
        counts[explorer.select(q[state], state, rng)] += 1  # type: ignore[attr-defined]
    return counts / n


@pytest.mark.parametrize("kind", ["boltzmann", "directed", "epsilon"])
def test_probabilities_are_what_select_draws_from(kind: str) -> None:
    rng = np.random.default_rng(3)
    q = rng.normal(size=(4, 3)) * 0.05
    if kind == "boltzmann":
        explorer: object = BoltzmannExploration(0.05)
    elif kind == "directed":
        explorer = DirectedExploration(4, 3, epsilon=0.02, nu=0.1, tau=0.05)
        for s, a in [(0, 0), (0, 0), (1, 2), (0, 1), (2, 0), (0, 0)]:
            explorer.record(s, a)
    else:
        explorer = EpsilonGreedy(0.3)
    probs = explorer.probabilities(q)  # type: ignore[attr-defined]
    assert probs.shape == q.shape
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-12)
    n = 20_000
    for state in range(4):
        freq = _empirical(explorer, q, state, n, seed=state)
        # binomial standard error of each frequency; 5 sigma leaves room for 12 checks
        sigma = np.sqrt(probs[state] * (1 - probs[state]) / n)
        assert np.all(np.abs(freq - probs[state]) <= 5 * sigma + 1e-12), (state, freq, probs)


def test_boltzmann_table_matches_the_row_function() -> None:
    q = np.array([[0.0, -1.0, 0.5], [2.0, 2.0, 2.0]])
    table = BoltzmannExploration(0.5).probabilities(q)
    for s in range(2):
        np.testing.assert_allclose(table[s], qorl.boltzmann_probabilities(q[s], 0.5))
    expected = np.exp(q[0] / 0.5) / np.exp(q[0] / 0.5).sum()
    np.testing.assert_allclose(table[0], expected)


def test_epsilon_greedy_probabilities_by_hand() -> None:
    table = EpsilonGreedy(0.3).probabilities(np.array([[0.0, 1.0, 0.5]]))
    np.testing.assert_allclose(table, [[0.1, 0.8, 0.1]])


def test_probabilities_reject_bad_tables() -> None:
    with pytest.raises(ValueError, match="n_states, n_actions"):
        BoltzmannExploration(0.1).probabilities(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        BoltzmannExploration(0.1).probabilities(np.array([[0.0, np.nan]]))
    with pytest.raises(ValueError, match="shape"):
        DirectedExploration(2, 2).probabilities(np.zeros((3, 2)))


# ---------------------------------------------------------------- agent snapshots
@pytest.mark.parametrize("method", ["q", "dyna", "ps", "ps+de", "ps+de+tr"])
def test_policy_snapshots_are_copies(method: str) -> None:
    env = gym.make("qorl/CupFinder-v0")
    potential = potential_table() if method == "ps+de+tr" else None
    agent = qorl.make_agent(method, n_states=189, n_actions=6, seed=0, potential=potential)
    train(agent, env, interactions=300, max_updates_per_step=200, seed=0)
    greedy = agent.greedy_policy()
    probs = agent.action_probabilities()
    assert greedy.shape == (189,) and probs.shape == (189, 6)
    assert [agent.greedy_action(s) for s in range(189)] == greedy.tolist()
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-12)
    q_before = agent.q.copy()
    greedy_before, probs_before = greedy.copy(), probs.copy()
    train(agent, env, interactions=300, max_updates_per_step=200)  # continues the loop
    assert not np.array_equal(agent.q, q_before)  # it kept learning ...
    np.testing.assert_array_equal(greedy, greedy_before)  # ... the snapshots did not move
    np.testing.assert_array_equal(probs, probs_before)
    greedy[0] = (greedy[0] + 1) % 6  # and writing to a snapshot changes nothing
    assert agent.greedy_policy()[0] == int(np.argmax(agent.q[0]))
    with pytest.raises(ValueError):
        agent.q[0, 0] = 1.0  # the live view is read-only


def test_behaviour_probabilities_follow_the_temperature() -> None:
    agent = qorl.make_agent("ps", n_states=2, n_actions=2, seed=0, tau=0.5, q_init=0.0)
    agent.observe(0, 1, 1.0, 1, True)
    agent.plan()
    probs = agent.action_probabilities()
    # Q(0, .) = [0, 1]: p(1 | 0) = e^(1/0.5) / (1 + e^(1/0.5))
    assert probs[0, 1] == pytest.approx(math.exp(2) / (1 + math.exp(2)))
    np.testing.assert_allclose(probs[1], [0.5, 0.5])


# ----------------------------------------------------------------------- evaluate
def test_greedy_path_on_frozen_lake_is_exact() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False)
    summary = evaluate(TablePolicy(_path_table(), 4), env, episodes=3, seed=0)
    assert [e.length for e in summary.episodes] == [6, 6, 6]
    assert summary.mean_return == 1.0 and summary.std_return == 0.0
    assert summary.exact_return == pytest.approx(1.0)
    assert summary.horizon == 100
    assert summary.success_rate is None  # FrozenLake reports no is_success
    assert [e.seed for e in summary.episodes] == [0, 1, 2]


def test_exact_return_agrees_with_monte_carlo_on_slippery_frozen_lake() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    table = TablePolicy(_path_table(), 4)
    n = 2000
    summary = evaluate(table, env, episodes=n, seed=123)
    p = summary.exact_return
    assert p is not None and 0.0 < p < 1.0
    # each return is 0 or 1 (a Bernoulli(p) draw): the mean's standard error is
    # sqrt(p (1 - p) / n); 4 standard errors fail by chance with probability 6e-5
    assert abs(summary.mean_return - p) <= 4 * math.sqrt(p * (1 - p) / n)


def test_exact_return_by_hand_with_a_short_horizon() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False)
    probs = TablePolicy(_path_table(), 4).probabilities()
    assert exact_return(env, probs, horizon=5) == 0.0  # the goal is 6 steps away
    assert exact_return(env, probs, horizon=6) == 1.0
    reward, cont, term, mu = model_arrays(env)
    assert mu[0] == 1.0 and reward.shape == (16, 4) and cont.shape == (16, 4, 16)
    np.testing.assert_allclose(cont.sum(axis=2) + term, 1.0)


def test_agent_policies_and_seeds() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    agent = qorl.make_agent("ps+de", n_states=16, n_actions=4, seed=0, tau=0.1)
    train(agent, env, interactions=2000, seed=0)
    greedy = evaluate(agent, env, episodes=20, seed=7)
    assert greedy.policy == "greedy" and greedy.exact_return is not None
    behaviour = evaluate(agent, env, episodes=20, seed=7, policy="behaviour")
    again = evaluate(agent, env, episodes=20, seed=7, policy="behaviour")
    assert behaviour.policy == "behaviour"
    assert behaviour.returns.tolist() == again.returns.tolist()  # one seed fixes it all
    assert [e.length for e in behaviour.episodes] == [e.length for e in again.episodes]
    expected = exact_return(env, agent.action_probabilities(), horizon=100)
    assert behaviour.exact_return == pytest.approx(expected)
    seeded = evaluate(agent, env, seed=[3, 5, 8])
    assert [e.seed for e in seeded.episodes] == [3, 5, 8]


def test_success_comes_from_is_success_on_cupfinder() -> None:
    env = gym.make("qorl/CupFinder-v0")
    from qorl.envs.cupfinder import ScriptedController

    controller = ScriptedController()

    def scripted(obs: int, rng: np.random.Generator) -> int:
        return controller.act(obs)

    summary = evaluate(scripted, env, episodes=5, seed=100)
    assert summary.policy == "callable" and summary.exact_return is None
    for e in summary.episodes:
        assert e.success == e.terminated
    assert summary.success_rate == pytest.approx(np.mean([e.terminated for e in summary.episodes]))


def test_max_steps_caps_and_counts_as_truncated() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False)
    stay = TablePolicy(np.zeros(16, dtype=np.int64), 4)  # always left: never ends
    summary = evaluate(stay, env, episodes=2, max_steps=7)
    assert [(e.length, e.truncated, e.terminated) for e in summary.episodes] == [
        (7, True, False)
    ] * 2
    custom = evaluate(stay, env, episodes=2, max_steps=7, success=lambda ep, info: ep.length < 7)
    assert custom.success_rate == 0.0


def test_summary_is_printable_and_serialisable() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False)
    summary = evaluate(TablePolicy(_path_table(), 4), env, episodes=2)
    assert str(summary).startswith("table policy, 2 episodes: return 1.000 +- 0.000, exact 1.0000")
    d = summary.to_dict()
    assert d["episodes"] == 2 and d["mean_return"] == 1.0 and d["success_rate"] is None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"policy": "random"}, "policy must be one of"),
        ({"episodes": 0}, "episodes must be a positive integer"),
        ({"seed": -1}, "seed must be None"),
        ({"seed": [1, 2], "episodes": 3}, "episodes=3 but 2 seeds"),
        ({"max_steps": 0}, "max_steps must be a positive integer"),
    ],
)
def test_bad_arguments(kwargs: dict, match: str) -> None:
    env = gym.make("FrozenLake-v1")
    agent = qorl.make_agent("q", n_states=16, n_actions=4, seed=0)
    with pytest.raises(ValueError, match=match):
        evaluate(agent, env, **kwargs)


def test_bad_policies() -> None:
    env = gym.make("FrozenLake-v1")
    with pytest.raises(ValueError, match="already one policy"):
        evaluate(TablePolicy(_path_table(), 4), env, policy="greedy")
    with pytest.raises(ValueError, match="expected a qorl Agent"):
        evaluate(42, env)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="sums to"):
        TablePolicy(np.array([[0.5, 0.4]]))
    with pytest.raises(ValueError, match="actions must lie"):
        TablePolicy(np.array([0, 4]), 4)
    with pytest.raises(ValueError, match="n_actions must be"):
        TablePolicy(np.array([0, 1]))
    with pytest.raises(ValueError, match="exposes no model"):
        model_arrays(gym.make("CartPole-v1"))


class _Chain(gym.Env[int, int]):
    """A noisy 5-state chain that can also run a table policy itself (a TableRollout)."""

    observation_space = gym.spaces.Discrete(5)
    action_space = gym.spaces.Discrete(2)

    def __init__(self) -> None:
        self.calls = 0
        self.s = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[int, dict]:
        super().reset(seed=seed)
        self.s = 0
        return 0, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        slip = self.np_random.random() < 0.2
        self.s = max(0, min(4, self.s + (1 if (action == 1) != slip else -1)))
        done = self.s == 4
        return self.s, 1.0 if done else -0.1, done, False, {"is_success": done}

    def rollout_table(self, actions, cumulative, seeds, max_steps, rng):  # type: ignore[no-untyped-def]
        self.calls += 1
        out = []
        for seed in seeds:
            s, _ = self.reset(seed=seed)
            total, n, done = 0.0, 0, False
            while n < max_steps and not done:
                if actions is not None:
                    a = int(actions[s])
                else:
                    row = cumulative[s]
                    a = min(int(np.searchsorted(row, rng.random() * row[-1], side="right")), 1)
                s, r, done, _, _ = self.step(a)
                total += r
                n += 1
            out.append((n, total, done, not done, done))
        return out


@pytest.mark.parametrize("table", [np.array([1, 1, 0, 1, 1]), np.full((5, 2), 0.5)])
def test_compiled_rollout_path_gives_the_python_loop_results(table: np.ndarray) -> None:
    policy = TablePolicy(table, 2) if table.ndim == 1 else TablePolicy(table)
    fast_env = gym.wrappers.TimeLimit(_Chain(), max_episode_steps=30)
    fast = evaluate(policy, fast_env, episodes=25, seed=4)
    assert fast_env.unwrapped.calls == 1  # type: ignore[attr-defined]
    # any other wrapper (it might change observations or rewards) forces the Python loop
    slow_env = gym.wrappers.TransformReward(
        gym.wrappers.TimeLimit(_Chain(), max_episode_steps=30), lambda r: r
    )
    slow = evaluate(policy, slow_env, episodes=25, seed=4)
    assert slow_env.unwrapped.calls == 0  # type: ignore[attr-defined]
    assert fast.episodes == slow.episodes
    assert 0 < fast.success_rate < 1  # type: ignore[operator]


# -------------------------------------------------------------- optimal policies
def test_discounted_optimal_policy_matches_value_iteration() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    reward, cont, _, _ = model_arrays(env)
    gamma = 0.9
    v = np.zeros(16)
    for _ in range(3000):  # naive value iteration, converged far below 1e-12
        v = (reward + gamma * cont @ v).max(axis=1)
    q = reward + gamma * cont @ v
    policy = discounted_optimal_policy(env, gamma)
    np.testing.assert_allclose(q[np.arange(16), policy], q.max(axis=1), rtol=0, atol=1e-10)
    first_best = np.argmax(q >= q.max(axis=1, keepdims=True) - 1e-10, axis=1)
    np.testing.assert_array_equal(policy, first_best)  # ties to the lowest index


def test_optima_by_hand_on_deterministic_tasks() -> None:
    lake = gym.make("FrozenLake-v1", is_slippery=False)
    assert finite_horizon_optimum(lake, horizon=5) == 0.0  # the goal is 6 steps away
    assert finite_horizon_optimum(lake, horizon=6) == 1.0
    assert best_stationary_return(lake, horizon=6).value == 1.0
    cliff = gym.make("CliffWalking-v1")
    best = best_stationary_return(cliff, horizon=500, gammas=(0.9, 0.99))
    assert best.value == -13.0 and best.gamma == 0.9  # 13 steps along the cliff
    assert best.per_gamma == {0.9: -13.0, 0.99: -13.0}
    assert finite_horizon_optimum(cliff, horizon=500) == -13.0


def test_gamma_caps_the_attainable_return_on_frozen_lake_8x8() -> None:
    env = gym.make("FrozenLake8x8-v1")
    best = best_stationary_return(env, horizon=200)
    assert best.value <= finite_horizon_optimum(env, horizon=200) + 1e-12
    # the gamma = 0.95-optimal policy plays safe too little: it gives up > 0.1 of success
    assert best.per_gamma[0.95] < best.value - 0.1
    assert best.gamma > 0.95
    assert GAMMA_GRID[0] == 0.9 and GAMMA_GRID[-1] == 0.99999 and 0.95 in GAMMA_GRID


def test_agents_and_tables_need_matching_discrete_spaces() -> None:
    agent = qorl.make_agent("q", n_states=16, n_actions=4, seed=0)
    with pytest.raises(ValueError, match="observation_space must be gymnasium.spaces.Discrete"):
        evaluate(agent, gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="16 entries for observation_space but the env has"):
        evaluate(agent, gym.make("FrozenLake8x8-v1"))
    with pytest.raises(ValueError, match="gamma must be a number in"):
        discounted_optimal_policy(gym.make("FrozenLake-v1"), 1.0)
