"""The exploration benchmarks: their true models against the papers' numbers, sampling,
and the exact optimum."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import qorl.envs  # noqa: F401  (registers the ids)
from qorl.envs.exploration import (
    ResetChainEnv,
    TabularMDP,
    optimal_gain,
    reset_chain_model,
    riverswim_model,
    sixarms_model,
)


def test_optimal_gain_of_a_periodic_two_state_cycle_is_its_hand_value() -> None:
    # 0 -> 1 (reward 0), 1 -> 0 (reward 1): period 2, gain 1/2; a second action in
    # state 0 that stays and pays 0.4 is worse (0.4 < 0.5).
    p = np.zeros((2, 2, 2))
    p[0, 0, 1] = p[1, 0, 0] = p[1, 1, 0] = p[0, 1, 0] = 1.0
    r = np.zeros((2, 2, 2))
    r[1, 0, 0] = r[1, 1, 0] = 1.0
    r[0, 1, 0] = 0.4
    assert optimal_gain(TabularMDP(p, r, np.array([1.0, 0.0]))) == pytest.approx(0.5, abs=1e-7)
    r[0, 1, 0] = 0.6  # now staying pays more than the cycle
    assert optimal_gain(TabularMDP(p, r, np.array([1.0, 0.0]))) == pytest.approx(0.6, abs=1e-7)


def test_riverswim_model_is_strehl_and_littmans() -> None:
    mdp = riverswim_model()
    p, r = mdp.transitions, mdp.rewards
    assert p.shape == (6, 2, 6) and np.allclose(p.sum(axis=2), 1.0)
    assert p[0, 1, 0] == 0.7 and p[0, 1, 1] == 0.3
    assert (p[3, 1, 4], p[3, 1, 3], p[3, 1, 2]) == (0.3, 0.6, 0.1)
    assert p[5, 1, 5] == 0.3 and p[5, 1, 4] == 0.7 and p[4, 0, 3] == 1.0
    assert r[0, 0, 0] == 5.0 and r[5, 1, 5] == 10_000.0 and r.sum() == 10_005.0
    assert list(mdp.start) == [0, 0.5, 0.5, 0, 0, 0]
    # always swimming right: the published optimum, 3.34M in 5000 steps
    assert optimal_gain(mdp) * 5000 == pytest.approx(3.344e6, rel=1e-3)


def test_sixarms_model_is_strehl_and_littmans() -> None:
    mdp = sixarms_model()
    p, r = mdp.transitions, mdp.rewards
    assert np.allclose(p.sum(axis=2), 1.0)
    assert [p[0, a, a + 1] for a in range(6)] == [1.0, 0.15, 0.10, 0.05, 0.03, 0.01]
    assert r[6, 5, 6] == 6000.0 and p[6, 0, 0] == 1.0 and r[1, 0, 1] == 50.0
    assert p[1, 4, 0] == 1.0 and r[3, 2, 3] == 300.0
    assert optimal_gain(mdp) == pytest.approx(6000.0)


def test_reset_chain_layout_is_seeded_and_forward_walk_reaches_the_reward() -> None:
    a, b = reset_chain_model(50, 3), reset_chain_model(50, 3)
    assert np.array_equal(a.transitions, b.transitions)
    assert not np.array_equal(a.transitions, reset_chain_model(50, 4).transitions)
    forward = a.transitions[np.arange(49), :, np.arange(1, 50)].argmax(axis=1)
    assert 10 < forward.sum() < 40  # both action indices go forward somewhere
    env = ResetChainEnv(50, layout_seed=3)
    state, _ = env.reset(seed=0)
    total = 0.0
    for s in range(49):
        state, reward, *_ = env.step(int(forward[s]))
        total += reward
    assert state == 49 and total == 0.0
    last = int(a.transitions[49, :, 49].argmax())
    assert env.step(last)[:2] == (49, 1.0) and env.step(1 - last)[:2] == (0, 0.0)
    with pytest.raises(ValueError, match="layout_seed"):
        reset_chain_model(50, -1)


@pytest.mark.parametrize("env_id", ["qorl/RiverSwim-v0", "qorl/SixArms-v0", "qorl/ResetChain-v0"])
def test_registered_ids_are_5000_step_continuing_gymnasium_envs(env_id: str) -> None:
    env = gym.make(env_id)
    assert env.spec is not None and env.spec.max_episode_steps == 5000
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=1)
    for _ in range(200):
        assert env.step(env.action_space.sample())[2] is False  # never terminates


def test_riverswim_samples_its_model() -> None:
    env = gym.make("qorl/RiverSwim-v0").unwrapped
    starts = {env.reset(seed=s)[0] for s in range(40)}
    assert starts == {1, 2}
    env.reset(seed=0)
    env._state = 3  # type: ignore[attr-defined]
    moves = []
    for _ in range(4000):
        env._state = 3  # type: ignore[attr-defined]
        moves.append(env.step(1)[0])
    freq = np.bincount(moves, minlength=6) / len(moves)
    assert freq[4] == pytest.approx(0.3, abs=0.03) and freq[2] == pytest.approx(0.1, abs=0.02)
