"""CupFinder's compiled rollout (the TableRollout protocol) equals evaluate's Python loop."""

from __future__ import annotations

import gymnasium as gym
import numba
import numpy as np
import pytest

import qorl  # noqa: F401  (registers the env)
from qorl.envs.cupfinder import CupFinderEnv, evaluate_policy
from qorl.evaluation import TablePolicy, TableRollout, evaluate

SEEDS = [2**32 + k for k in range(12)]


class _PythonLoop(gym.Wrapper):  # type: ignore[type-arg]
    """Not a bookkeeping wrapper: evaluate steps through it in Python."""


def _tables(n_obs: int) -> list[TablePolicy]:
    rng = np.random.default_rng(7)
    probs = rng.dirichlet(np.full(6, 0.5), size=n_obs)
    probs[:5] = 0.0
    probs[:5, 2] = 1.0  # deterministic rows and zero-probability actions in a stochastic table
    return [TablePolicy(probs), TablePolicy(rng.integers(6, size=n_obs), 6)]


@numba.njit
def _draws(rng: np.random.Generator, n: int) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        out[i] = rng.random()
    return out


def test_numba_generator_draws_numpy_stream() -> None:
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    assert np.array_equal(_draws(a, 500), b.random(500))
    assert a.random() == b.random()  # the compiled draws advanced the caller's generator


def test_cupfinder_implements_table_rollout() -> None:
    assert isinstance(CupFinderEnv(), TableRollout)


@pytest.mark.parametrize("memory", [0, 5])
@pytest.mark.parametrize("max_steps", [300, 2500])  # 2500 crosses a 2048-row noise block
def test_compiled_rollout_equals_python_loop(memory: int, max_steps: int) -> None:
    n_obs = 189 if memory == 0 else 216
    for policy in _tables(n_obs):
        compiled = evaluate(policy, CupFinderEnv(memory=memory), seed=SEEDS, max_steps=max_steps)
        loop = evaluate(
            policy, _PythonLoop(CupFinderEnv(memory=memory)), seed=SEEDS, max_steps=max_steps
        )
        assert compiled.episodes == loop.episodes
        assert {e.truncated for e in compiled.episodes} == {True, False} or policy.deterministic


def test_compiled_rollout_through_gym_make_honours_the_time_limit() -> None:
    policy = _tables(189)[0]
    env = gym.make("qorl/CupFinder-v0", max_episode_steps=40)
    compiled = evaluate(policy, env, seed=SEEDS)
    loop = evaluate(
        policy, _PythonLoop(gym.make("qorl/CupFinder-v0", max_episode_steps=40)), seed=SEEDS
    )
    assert compiled.episodes == loop.episodes
    assert max(e.length for e in compiled.episodes) <= 40


def test_camera_perception_rollout_equals_python_loop() -> None:
    policy = _tables(189)[0]
    seeds = SEEDS[:2]
    compiled = evaluate(policy, CupFinderEnv(perception="camera"), seed=seeds, max_steps=30)
    loop = evaluate(
        policy, _PythonLoop(CupFinderEnv(perception="camera")), seed=seeds, max_steps=30
    )
    assert compiled.episodes == loop.episodes


def test_action_table_rollout_equals_evaluate_policy() -> None:
    table = np.random.default_rng(2).integers(6, size=189)
    old = evaluate_policy(table, SEEDS, max_steps=500)
    new = evaluate(TablePolicy(table, 6), CupFinderEnv(), seed=SEEDS, max_steps=500)
    assert [e.length for e in new.episodes] == old.actions_to_target.tolist()
    assert [e.success for e in new.episodes] == old.success.tolist()


def test_rollout_table_rejects_bad_tables() -> None:
    env = CupFinderEnv()
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="exactly one"):
        env.rollout_table(None, None, [0], 10, rng)
    with pytest.raises(ValueError, match=r"\(189,\)"):
        env.rollout_table(np.zeros(216, dtype=np.int64), None, [0], 10, rng)
    with pytest.raises(ValueError, match="cumulative"):
        env.rollout_table(None, np.ones((189, 5)), [0], 10, rng)
    with pytest.raises(ValueError, match="max_steps"):
        env.rollout_table(np.zeros(189, dtype=np.int64), None, [0], 0, rng)
