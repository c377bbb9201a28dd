"""Shared pieces of the agents: input checks, exploration and shaping construction."""

from __future__ import annotations

import numpy as np

from qorl._types import FloatArray
from qorl.exploration.boltzmann import BoltzmannExploration
from qorl.exploration.directed import DirectedExploration
from qorl.model.tabular import check_index, check_reward
from qorl.shaping.potential import Potential, PotentialShaping

#: Exploration strategies the agents can be built with.
EXPLORATIONS = ("boltzmann", "directed")


def check_size(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def check_experience(
    n_states: int,
    n_actions: int,
    state: object,
    action: object,
    reward: object,
    next_state: object,
    terminated: object,
) -> tuple[int, int, float, int, bool]:
    """Validate one experience; return it normalised."""
    s = check_index("state", state, n_states)
    a = check_index("action", action, n_actions)
    r = check_reward(reward)
    s2 = check_index("next_state", next_state, n_states)
    if not isinstance(terminated, (bool, np.bool_)):
        raise ValueError(f"terminated must be a bool, got {terminated!r}")
    return s, a, r, s2, bool(terminated)


def resolve_tau(tau: float | None) -> float:
    if tau is None:
        from qorl.agents.registry import DEFAULT_TAU

        return DEFAULT_TAU
    return tau


def make_exploration(
    name: str, n_states: int, n_actions: int, *, tau: float, epsilon: float, nu: float
) -> BoltzmannExploration | DirectedExploration:
    """Build the exploration strategy called ``name`` (one of :data:`EXPLORATIONS`)."""
    if name == "boltzmann":
        return BoltzmannExploration(tau)
    if name == "directed":
        return DirectedExploration(n_states, n_actions, epsilon=epsilon, nu=nu, tau=tau)
    raise ValueError(f"exploration must be one of {EXPLORATIONS}, got {name!r}")


def make_shaping(
    potential: Potential | None, n_states: int, gamma: float
) -> PotentialShaping | None:
    """A PotentialShaping with Phi tabulated over the states (so it can be saved), or None."""
    if potential is None:
        return None
    table = PotentialShaping(potential, gamma).as_array(n_states)
    return PotentialShaping(table, gamma)


def greedy(q_row: FloatArray) -> int:
    """argmax with ties to the lowest index."""
    return int(np.argmax(q_row))
