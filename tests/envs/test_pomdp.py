"""The small POMDPs of qorl.envs.pomdp: layout, observations, exact values and gradients."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import qorl.envs  # noqa: F401  (registers the envs)
from qorl.envs.pomdp import CheeseMazeEnv, FourByThreeEnv
from qorl.envs.pomdp.four_by_three import CELLS, OBSERVATIONS


def test_cheese_maze_aliases_as_documented() -> None:
    env = CheeseMazeEnv()
    assert env.n_hidden == 11 and env.n_observations == 7 and env.n_actions == 4
    obs = env.obs
    assert obs[1] == obs[3] and obs[5] == obs[6] == obs[7] and obs[8] == obs[9]
    assert len({obs[0], obs[1], obs[2], obs[4], obs[5], obs[8], obs[10]}) == 7
    # south from 6 reaches the cheese; north from 0 stays
    assert env.T[6, 2, 10] == 1.0 and env.T[0, 0, 0] == 1.0


def test_four_by_three_observes_walls_left_and_right() -> None:
    env = FourByThreeEnv()
    names = {cell: OBSERVATIONS[o] for cell, o in zip(CELLS, env.obs, strict=True)}
    assert names[(1, 1)] == names[(1, 3)] == names[(3, 2)] == "left"
    assert names[(1, 2)] == "both" and names[(4, 1)] == "right"
    assert names[(2, 1)] == names[(3, 3)] == "neither"
    # north from (1, 1): 0.8 to (1, 2), 0.1 east to (2, 1), 0.1 west: the border, stays
    s = CELLS.index((1, 1))
    assert env.T[s, 0, CELLS.index((1, 2))] == pytest.approx(0.8)
    assert env.T[s, 0, CELLS.index((2, 1))] == pytest.approx(0.1)
    assert env.T[s, 0, s] == pytest.approx(0.1)


def test_the_value_of_a_policy_by_hand() -> None:
    """Cheese maze, the policy 'south' everywhere: from cell 6 the cheese is one step
    away (+1 at the first step, not discounted), from cell 2 two steps (2 -> 6 -> cheese,
    worth 0.95); every other start stays in a dead end or against a wall forever, so
    J = (1/10) (1 + 0.95) = 0.195."""
    env = CheeseMazeEnv()
    south = np.zeros((7, 4))
    south[:, 2] = 1.0
    assert env.policy_value(south) == pytest.approx(0.195)


@pytest.mark.parametrize("env", [CheeseMazeEnv(), FourByThreeEnv()], ids=["cheese", "4x3"])
def test_the_exact_gradient_matches_finite_differences(env) -> None:
    rng = np.random.default_rng(0)
    theta = rng.normal(size=(env.n_observations, env.n_actions))

    def value(th: np.ndarray) -> float:
        p = np.exp(th - th.max(axis=1, keepdims=True))
        return env.policy_value(p / p.sum(axis=1, keepdims=True))

    p = np.exp(theta - theta.max(axis=1, keepdims=True))
    _, grad = env.policy_gradient(p / p.sum(axis=1, keepdims=True))
    h = 1e-6
    for o in range(env.n_observations):
        for a in range(env.n_actions):
            up, down = theta.copy(), theta.copy()
            up[o, a] += h
            down[o, a] -= h
            assert grad[o, a] == pytest.approx((value(up) - value(down)) / (2 * h), abs=1e-6)


@pytest.mark.parametrize("env_id", ["qorl/CheeseMaze-v0", "qorl/FourByThree-v0"])
def test_registered_envs_pass_gymnasiums_checker(env_id: str) -> None:
    env = gym.make(env_id)
    check_env(env.unwrapped)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs) and "state" in info


def test_a_bad_policy_is_refused() -> None:
    env = CheeseMazeEnv()
    with pytest.raises(ValueError, match="memoryless policy"):
        env.policy_value(np.ones((3, 4)) / 4)
    with pytest.raises(ValueError, match="probability distribution"):
        env.policy_value(np.ones((7, 4)))
