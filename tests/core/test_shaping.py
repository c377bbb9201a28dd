"""Transformed reward: the shaping term, the wrapper, and policy invariance."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from qorl.model.tabular import TabularModel
from qorl.planning.value_iteration import ValueIteration
from qorl.shaping.potential import PotentialShaping, shaping_term
from qorl.shaping.wrapper import PotentialShapingWrapper

from ._reference import dense_model, naive_value_iteration


def test_shaping_term_by_hand() -> None:
    assert shaping_term(2.0, 5.0, 0.9, False) == pytest.approx(0.9 * 5.0 - 2.0)  # 2.5
    assert shaping_term(2.0, 5.0, 0.9, True) == pytest.approx(-2.0)  # Phi(terminal) = 0
    assert shaping_term(0.0, 0.0, 0.5, False) == 0.0
    with pytest.raises(ValueError, match="gamma"):
        shaping_term(1.0, 1.0, 1.1, False)
    with pytest.raises(ValueError, match="phi_s_next"):
        shaping_term(1.0, float("nan"), 0.9, False)


def test_potential_shaping_array_and_callable() -> None:
    table = np.array([0.0, 1.0, 3.0])
    a = PotentialShaping(table, 0.5)
    b = PotentialShaping(lambda s: float(table[s]), 0.5)
    for shaping in (a, b):
        assert shaping.term(1, 2, False) == pytest.approx(0.5 * 3.0 - 1.0)
        assert shaping.term(2, 1, True) == pytest.approx(-3.0)
        assert shaping.transform(1.0, 0, 2, False) == pytest.approx(1.0 + 1.5)
    np.testing.assert_array_equal(b.as_array(3), table)
    with pytest.raises(ValueError, match="potential"):
        PotentialShaping(np.array([0.0, np.inf]), 0.9)
    with pytest.raises(ValueError, match="potential"):
        PotentialShaping(np.zeros((2, 2)), 0.9)
    with pytest.raises(ValueError, match="state"):
        a.term(3, 0, False)


def test_wrapper_adds_f_and_zeroes_terminal_potential() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False)  # 4x4, goal 15, start 0
    phi = np.arange(16, dtype=np.float64)
    wrapped = PotentialShapingWrapper(env, phi, gamma=0.9)
    obs, _ = wrapped.reset(seed=0)
    assert obs == 0
    obs, r, term, trunc, info = wrapped.step(2)  # right -> 1
    assert obs == 1 and r == pytest.approx(0.9 * 1 - 0) and info["original_reward"] == 0.0
    obs, r, term, _, _ = wrapped.step(1)  # down -> 5, a hole: terminal, Phi(terminal) = 0
    assert obs == 5 and term and r == pytest.approx(0.0 - 1.0)
    with pytest.raises(ValueError, match="potential has 3 values"):
        PotentialShapingWrapper(gym.make("FrozenLake-v1"), np.zeros(3), 0.9)
    with pytest.raises(ValueError, match="observation_space"):
        PotentialShapingWrapper(gym.make("CartPole-v1"), np.zeros(3), 0.9)


def test_wrapper_truncation_keeps_potential() -> None:
    env = gym.make("FrozenLake-v1", is_slippery=False, max_episode_steps=1)
    wrapped = PotentialShapingWrapper(env, np.arange(16, dtype=np.float64), gamma=0.5)
    wrapped.reset(seed=0)
    obs, r, term, trunc, _ = wrapped.step(2)
    assert trunc and not term and r == pytest.approx(0.5 * 1.0)


@given(st.integers(2, 6), st.integers(2, 3), st.data())
def test_shaping_leaves_the_optimal_policy_unchanged(
    n_states: int, n_actions: int, data: st.DataObject
) -> None:
    """On the ML model, Q'(s, a) = Q(s, a) - Phi(s) exactly (Ng et al. 1999), so argmax is equal."""
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    gamma = 0.9
    experiences = []
    for s in range(n_states):
        for a in range(n_actions):
            for _ in range(3):
                experiences.append(
                    (
                        s,
                        a,
                        float(rng.normal()),
                        int(rng.integers(n_states)),
                        bool(rng.random() < 0.2),
                    )
                )
    phi = rng.uniform(-5, 5, n_states)
    shaping = PotentialShaping(phi, gamma)
    shaped = [(s, a, shaping.transform(r, s, s2, t), s2, t) for s, a, r, s2, t in experiences]
    q = naive_value_iteration(*dense_model(n_states, n_actions, experiences), gamma)
    q_shaped = naive_value_iteration(*dense_model(n_states, n_actions, shaped), gamma)
    np.testing.assert_allclose(q_shaped, q - phi[:, None], atol=1e-9)
    gaps = np.sort(q, axis=1)[:, -1] - np.sort(q, axis=1)[:, -2]
    clear = gaps > 1e-6
    np.testing.assert_array_equal(q.argmax(axis=1)[clear], q_shaped.argmax(axis=1)[clear])
    # and the library's planner agrees on the shaped model
    model = TabularModel(n_states, n_actions)
    for e in shaped:
        model.update(*e)
    vi = ValueIteration(model, gamma, 1e-10)
    vi.plan()
    np.testing.assert_array_equal(vi.q.argmax(axis=1)[clear], q.argmax(axis=1)[clear])
