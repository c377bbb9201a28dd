"""qorl: quasi-online reinforcement learning for robots.

An implementation of "Quasi-online reinforcement learning for robots" (ICRA 2006):
a maximum-likelihood tabular model learned online, parallel anytime Prioritized
Sweeping and value iteration on it, Q-learning, Boltzmann and directed exploration,
potential-based transformed rewards, and the paper's CupFinder robot task.

Public names are imported lazily (``qorl.PrioritizedSweeping`` loads the planner
module on first use), so ``import qorl`` stays cheap; it does register the
Gymnasium environment ``qorl/CupFinder-v0``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from qorl._version import __version__
from qorl.envs import register_envs

_LAZY: dict[str, str] = {
    "TabularModel": "qorl.model.tabular",
    "ValueIteration": "qorl.planning.value_iteration",
    "PrioritizedSweeping": "qorl.planning.prioritized_sweeping",
    "boltzmann_probabilities": "qorl.exploration.boltzmann",
    "BoltzmannExploration": "qorl.exploration.boltzmann",
    "DirectedExploration": "qorl.exploration.directed",
    "EpsilonGreedy": "qorl.exploration.epsilon_greedy",
    "Exploration": "qorl.exploration.base",
    "PotentialShaping": "qorl.shaping.potential",
    "shaping_term": "qorl.shaping.potential",
    "PotentialShapingWrapper": "qorl.shaping.wrapper",
    "Agent": "qorl.agents.base",
    "QLearningAgent": "qorl.agents.q_learning",
    "ModelBasedAgent": "qorl.agents.model_based",
    "make_agent": "qorl.agents.registry",
    "METHODS": "qorl.agents.registry",
    "load_agent": "qorl.agents.persistence",
    "evaluate": "qorl.evaluation",
    "EvaluationSummary": "qorl.evaluation",
    "TablePolicy": "qorl.evaluation",
    "train": "qorl.training",
    "Callback": "qorl.training",
    "Transition": "qorl.training",
    "discretize": "qorl.envs.discretize",
    "BoxEncoder": "qorl.envs.discretize",
}

__all__ = [
    "Agent",
    "BoltzmannExploration",
    "BoxEncoder",
    "Callback",
    "DirectedExploration",
    "EpsilonGreedy",
    "EvaluationSummary",
    "Exploration",
    "METHODS",
    "ModelBasedAgent",
    "PotentialShaping",
    "PotentialShapingWrapper",
    "PrioritizedSweeping",
    "QLearningAgent",
    "TablePolicy",
    "TabularModel",
    "Transition",
    "ValueIteration",
    "__version__",
    "boltzmann_probabilities",
    "discretize",
    "evaluate",
    "load_agent",
    "make_agent",
    "register_envs",
    "shaping_term",
    "train",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'qorl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__


if TYPE_CHECKING:  # pragma: no cover - for type checkers only
    from qorl.agents.base import Agent
    from qorl.agents.model_based import ModelBasedAgent
    from qorl.agents.persistence import load_agent
    from qorl.agents.q_learning import QLearningAgent
    from qorl.agents.registry import METHODS, make_agent
    from qorl.envs.discretize import BoxEncoder, discretize
    from qorl.evaluation import EvaluationSummary, TablePolicy, evaluate
    from qorl.exploration.base import Exploration
    from qorl.exploration.boltzmann import BoltzmannExploration, boltzmann_probabilities
    from qorl.exploration.directed import DirectedExploration
    from qorl.exploration.epsilon_greedy import EpsilonGreedy
    from qorl.model.tabular import TabularModel
    from qorl.planning.prioritized_sweeping import PrioritizedSweeping
    from qorl.planning.value_iteration import ValueIteration
    from qorl.shaping.potential import PotentialShaping, shaping_term
    from qorl.shaping.wrapper import PotentialShapingWrapper
    from qorl.training import Callback, Transition, train

register_envs()
