"""Bad input: every public entry point raises a ValueError naming the parameter *and* the value."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest

import qorl
from qorl.training import train

MODEL = qorl.TabularModel(3, 2)


def _ps() -> qorl.PrioritizedSweeping:
    return qorl.PrioritizedSweeping(qorl.TabularModel(3, 2))


CASES: list[tuple[str, Callable[[], object], str]] = [
    ("gamma high", lambda: qorl.PrioritizedSweeping(MODEL, gamma=1.5), r"gamma .*got 1\.5"),
    ("gamma low", lambda: qorl.ValueIteration(MODEL, gamma=-0.1), r"gamma .*got -0\.1"),
    ("gamma nan", lambda: qorl.make_agent("q", 3, 2, gamma=float("nan")), r"gamma .*got nan"),
    ("theta", lambda: qorl.ValueIteration(MODEL, theta=-1e-4), r"theta .*got -0\.0001"),
    ("tau zero", lambda: qorl.make_agent("ps", 3, 2, tau=0.0), r"tau .*got 0\.0"),
    ("tau negative", lambda: qorl.BoltzmannExploration(-2.0), r"tau .*got -2\.0"),
    ("tau probabilities", lambda: qorl.boltzmann_probabilities(np.zeros(2), -1), r"tau .*got -1"),
    ("budget", lambda: _ps().plan(max_updates=-5), r"max_updates .*got -5"),
    ("budget float", lambda: _ps().plan(max_updates=2.5), r"max_updates .*got 2\.5"),
    ("deadline", lambda: _ps().plan(deadline="soon"), r"deadline .*got 'soon'"),
    (
        "agent budget",
        lambda: qorl.make_agent("q", 3, 2).plan(max_updates=-1),
        r"max_updates .*got -1",
    ),
    (
        "train budget",
        lambda: train(
            qorl.make_agent("ps", 16, 4),
            gym.make("FrozenLake-v1"),
            interactions=3,
            max_updates_per_step=-2,
        ),
        r"max_updates_per_step .*got -2",
    ),
    (
        "interactions",
        lambda: train(qorl.make_agent("ps", 16, 4), gym.make("FrozenLake-v1"), interactions=-1),
        r"interactions .*got -1",
    ),
    ("state", lambda: MODEL.update(3, 0, 0.0, 0, False), r"state .*got 3"),
    ("action", lambda: MODEL.update(0, -1, 0.0, 0, False), r"action .*got -1"),
    ("next_state", lambda: MODEL.update(0, 0, 0.0, 9, False), r"next_state .*got 9"),
    ("reward nan", lambda: MODEL.update(0, 0, float("nan"), 0, False), r"reward .*got nan"),
    ("reward inf", lambda: MODEL.update(0, 0, float("-inf"), 0, False), r"reward .*got -inf"),
    ("agent state", lambda: qorl.make_agent("ps+de", 3, 2).act(7), r"state .*got 7"),
    (
        "agent reward",
        lambda: qorl.make_agent("q", 3, 2).observe(0, 0, np.inf, 1, False),
        r"reward .*got inf",
    ),
    ("promote", lambda: _ps().promote(0, 2), r"action .*got 2"),
    ("alpha", lambda: qorl.make_agent("q", 3, 2, alpha=0.0), r"alpha .*got 0\.0"),
    ("epsilon", lambda: qorl.make_agent("ps+de", 3, 2, epsilon=-0.02), r"epsilon .*got -0\.02"),
    ("nu", lambda: qorl.make_agent("ps+de", 3, 2, nu=1.0), r"nu .*got 1\.0"),
    ("seed", lambda: qorl.make_agent("ps", 3, 2, seed=-3), r"seed .*got -3"),
    ("n_states", lambda: qorl.make_agent("ps", 0, 2), r"n_states .*got 0"),
    ("method", lambda: qorl.make_agent("sarsa", 3, 2), r"method .*got 'sarsa'"),
    ("potential", lambda: qorl.PotentialShaping(np.array([0.0, np.nan])), r"potential\[1\] = nan"),
    ("phi", lambda: qorl.shaping_term(np.inf, 0.0, 0.9, False), r"phi_s .*got inf"),
    (
        "observation space",
        lambda: train(qorl.make_agent("ps", 3, 2), gym.make("CartPole-v1"), interactions=1),
        r"observation_space must be gymnasium.spaces.Discrete, got Box\(",
    ),
    (
        "tuple space",
        lambda: train(qorl.make_agent("ps", 3, 2), gym.make("Blackjack-v1"), interactions=1),
        r"observation_space .*got Tuple\(Discrete\(32\)",
    ),
]


@pytest.mark.parametrize(("case", "call", "message"), CASES, ids=[c[0] for c in CASES])
def test_error_names_the_parameter_and_the_value(
    case: str, call: Callable[[], object], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        call()
    assert MODEL.n_experiences == 0  # the shared model was never half-updated


def test_action_space_that_is_not_discrete_is_named() -> None:
    class BoxActions(gym.Env[int, np.ndarray]):
        observation_space = gym.spaces.Discrete(3)
        action_space = gym.spaces.Box(-1.0, 1.0, (2,))

    with pytest.raises(
        ValueError,
        match=r"action_space must be gymnasium.spaces.Discrete, got Box\(-1\.0, 1\.0, \(2,\)",
    ):
        train(qorl.make_agent("ps", 3, 2), BoxActions(), interactions=1)
