"""make_agent: sizes from a Discrete env, every keyword documented and named in its
error, and every default taken from the one constant of its layer."""

from __future__ import annotations

import inspect
import re

import gymnasium as gym
import numpy as np
import pytest

import qorl.agents.registry
from qorl import _validation
from qorl.agents import DEFAULT_ALPHA
from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.q_learning import QLearningAgent
from qorl.agents.registry import METHODS, make_agent
from qorl.agents.scale_free import AUTO
from qorl.exploration import DEFAULT_EPSILON, DEFAULT_NU, DEFAULT_TAU
from qorl.exploration.boltzmann import BoltzmannExploration
from qorl.exploration.directed import DirectedExploration
from qorl.planning import DEFAULT_Q_INIT, DEFAULT_THETA
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
from qorl.planning.value_iteration import ValueIteration
from qorl.shaping.potential import PotentialShaping
from qorl.shaping.wrapper import PotentialShapingWrapper
from qorl.training import train

OVERRIDES = {
    "q": {
        "alpha": 0.5,
        "alpha_schedule": "constant",
        "exploration": "directed",
        "epsilon": 0.1,
        "epsilon_per_scale": 0.1,
        "nu": 0.5,
        "q_init": 1.0,
    },
    "ps": {
        "theta": 0.01,
        "planner": "vi",
        "exploration": "directed",
        "epsilon": 0.1,
        "epsilon_per_scale": 0.1,
        "nu": 0.5,
        "q_init": 1.0,
    },
}
COMMON = ("method", "n_states", "n_actions", "env", "seed", "gamma", "tau", "potential")


def _potential(method: str) -> np.ndarray | None:
    return np.zeros(16) if method == "ps+de+tr" else None


@pytest.mark.parametrize("method", METHODS)
def test_sizes_come_from_a_discrete_env(method: str) -> None:
    env = gym.make("FrozenLake-v1")
    agent = make_agent(method, env=env, seed=0, potential=_potential(method))
    assert (agent.n_states, agent.n_actions) == (16, 4)
    same = make_agent(method, 16, 4, env=env, seed=0, potential=_potential(method))
    assert (same.n_states, same.n_actions) == (16, 4)
    train(agent, env, interactions=20)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            {"env": gym.make("CartPole-v1")},
            r"^observation_space must be gymnasium.spaces.Discrete, got Box\(",
        ),
        (
            {"env": gym.make("Blackjack-v1")},
            r"^observation_space must be gymnasium.spaces.Discrete, got Tuple\(",
        ),
        (
            {"env": gym.make("FrozenLake-v1"), "n_states": 15},
            r"^n_states=15 does not match .*Discrete\(16\)",
        ),
        (
            {"env": gym.make("FrozenLake-v1"), "n_actions": 5},
            r"^n_actions=5 does not match .*Discrete\(4\)",
        ),
        ({}, r"^make_agent needs n_states and n_actions, or env="),
        ({"n_states": 3}, r"^make_agent needs n_states and n_actions"),
    ],
)
def test_a_bad_env_or_size_gets_one_line(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message) as info:
        make_agent("ps", **kwargs)
    assert "\n" not in str(info.value)


def test_a_discrete_space_must_start_at_zero() -> None:
    class Shifted(gym.Env[int, int]):
        observation_space = gym.spaces.Discrete(3, start=1)
        action_space = gym.spaces.Discrete(2)

    with pytest.raises(
        ValueError, match=r"observation_space must be a Discrete space starting at 0"
    ):
        make_agent("q", env=Shifted())


@pytest.mark.parametrize("method", METHODS)
def test_every_accepted_keyword_is_in_the_error_and_the_docstring(method: str) -> None:
    overrides = OVERRIDES["q" if method == "q" else "ps"]
    accepted = [*COMMON, *overrides]
    with pytest.raises(ValueError) as info:
        make_agent(method, 4, 2, potential=np.zeros(4) if "tr" in method else None, sarsa=1)
    message = str(info.value)
    assert "'sarsa'" in message
    listed = set(re.findall(r"\w+", message.split("accepts:")[1]))
    assert set(accepted) <= listed, set(accepted) - listed
    doc = make_agent.__doc__ or ""
    for name in [*inspect.signature(make_agent).parameters, *overrides]:
        if name != "overrides":
            assert re.search(rf"\b{name}\b", doc), name
    for name, value in overrides.items():  # and every one of them is really accepted
        if method == "ps+de+tr" and name == "planner":
            continue
        make_agent(method, 4, 2, potential=np.zeros(4) if "tr" in method else None, **{name: value})


def test_the_old_keywords_still_work() -> None:
    agent = make_agent("ps+de", 4, 2, seed=1, gamma=0.9, tau=0.5, theta=0.001)
    assert isinstance(agent, ModelBasedAgent)
    assert agent.get_config() == {
        "planner": "ps",
        "exploration": "directed",
        "gamma": 0.9,
        "theta": 0.001,
        "tau": 0.5,
        "epsilon": "auto",
        "nu": DEFAULT_NU,
        "q_init": "auto",
        "epsilon_per_scale": qorl.exploration.EPSILON_PER_SCALE,
    }


def _default(callable_: object, name: str) -> object:
    return inspect.signature(callable_).parameters[name].default  # type: ignore[arg-type]


def test_each_default_is_the_constant_of_its_layer() -> None:
    """Every signature refers to the one named constant (the same object, not a copy):
    the components built on their own use the absolute values of their layer, the
    agents and make_agent the scale-free "auto"."""
    gamma = _validation.DEFAULT_GAMMA
    for owner in (
        PrioritizedSweeping,
        ValueIteration,
        PotentialShaping,
        PotentialShapingWrapper,
        QLearningAgent,
        ModelBasedAgent,
    ):
        assert _default(owner, "gamma") is gamma, owner
    assert _default(make_agent, "gamma") is AUTO  # 1 - 1/H from the env, else DEFAULT_GAMMA
    for owner in (PrioritizedSweeping, ValueIteration):
        assert _default(owner, "theta") is DEFAULT_THETA, owner
        assert _default(owner, "q_init") is DEFAULT_Q_INIT, owner
    for owner in (BoltzmannExploration, DirectedExploration):
        assert _default(owner, "tau") is DEFAULT_TAU, owner
    assert _default(DirectedExploration, "epsilon") is DEFAULT_EPSILON
    for owner in (QLearningAgent, ModelBasedAgent, make_agent):
        assert _default(owner, "tau") is AUTO, owner
    for owner in (QLearningAgent, ModelBasedAgent):
        assert _default(owner, "epsilon") is AUTO, owner
        assert _default(owner, "q_init") is AUTO, owner
    assert _default(ModelBasedAgent, "theta") is AUTO
    for owner in (DirectedExploration, QLearningAgent, ModelBasedAgent):
        assert _default(owner, "nu") is DEFAULT_NU, owner
    assert _default(QLearningAgent, "alpha") is DEFAULT_ALPHA
    assert qorl.agents.registry.DEFAULT_TAU is DEFAULT_TAU  # the old import path


def test_make_agent_builds_with_the_layer_defaults() -> None:
    q = make_agent("q", 4, 2)
    assert isinstance(q, QLearningAgent)
    assert (q.alpha, q.gamma, q.get_config()["tau"]) == (
        DEFAULT_ALPHA,
        _validation.DEFAULT_GAMMA,
        "auto",
    )
    de = make_agent("ps+de", 4, 2)
    assert isinstance(de, ModelBasedAgent)
    assert de.get_config() == {
        "planner": "ps",
        "exploration": "directed",
        "gamma": _validation.DEFAULT_GAMMA,
        "theta": "auto",
        "tau": "auto",
        "epsilon": "auto",
        "nu": DEFAULT_NU,
        "q_init": "auto",
        "epsilon_per_scale": qorl.exploration.EPSILON_PER_SCALE,
    }
    assert not de.q.any() and DEFAULT_Q_INIT == 0.0
