"""Shared pieces of the agents: building the explorer and the shaping, state-dict helpers."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from qorl._types import FloatArray
from qorl._validation import check_real, check_tau
from qorl.agents.scale_free import AUTO, RewardScale, auto_or
from qorl.exploration.base import Exploration
from qorl.exploration.boltzmann import BoltzmannExploration
from qorl.exploration.directed import DirectedExploration
from qorl.shaping.potential import Potential, PotentialShaping

#: Exploration strategies the agents can be built with.
EXPLORATIONS = ("boltzmann", "directed")


def make_exploration(
    name: str, n_states: int, n_actions: int, *, tau: float, epsilon: float, nu: float
) -> Exploration:
    """Build the exploration strategy called ``name`` (one of :data:`EXPLORATIONS`)."""
    if name == "boltzmann":
        return BoltzmannExploration(tau)
    if name == "directed":
        return DirectedExploration(n_states, n_actions, epsilon=epsilon, nu=nu, tau=tau)
    raise ValueError(f"exploration must be one of {EXPLORATIONS}, got {name!r}")


def make_auto_exploration(
    name: str, n_states: int, n_actions: int, *, tau: object, epsilon: object, nu: float
) -> tuple[Exploration, dict[str, bool]]:
    """The exploration strategy ``name`` with ``tau`` and ``epsilon`` each a number or
    ``"auto"``, and which of them follow the reward scale (``{"tau": ..., "epsilon":
    ...}``; epsilon only for directed exploration). An ``"auto"`` tau starts at inf
    (uniform) and an ``"auto"`` epsilon at 0, as for a reward scale of 0."""
    fixed_tau = auto_or("tau", tau, check_tau)
    fixed_epsilon = auto_or(
        "epsilon", epsilon, lambda v: check_real("epsilon", v, low=0.0, finite=True)
    )
    explorer = make_exploration(
        name,
        n_states,
        n_actions,
        tau=float("inf") if fixed_tau is None else fixed_tau,
        epsilon=0.0 if fixed_epsilon is None else fixed_epsilon,
        nu=nu,
    )
    auto = {"tau": fixed_tau is None, "epsilon": fixed_epsilon is None and name == "directed"}
    return explorer, auto


def check_epsilon_per_scale(value: object) -> float:
    """The factor of an ``"auto"`` epsilon: a finite number >= 0."""
    return check_real("epsilon_per_scale", value, low=0.0, finite=True)


def rescale_explorer(
    explorer: Exploration,
    scale: RewardScale,
    auto: Mapping[str, bool],
    tau_per_scale: float,
    epsilon_per_scale: float,
) -> None:
    """Set the explorer's ``"auto"`` settings (``auto[name]`` True) from the reward scale:
    tau = tau_per_scale * S (inf while S = 0), epsilon = epsilon_per_scale * S."""
    if auto["tau"] and isinstance(explorer, (BoltzmannExploration, DirectedExploration)):
        explorer.tau = scale.temperature(tau_per_scale)
    if auto["epsilon"] and isinstance(explorer, DirectedExploration):
        explorer.epsilon = scale.per_scale(epsilon_per_scale)


def mark_auto(
    config: dict[str, Any], auto: Mapping[str, bool], epsilon_per_scale: float
) -> dict[str, Any]:
    """An agent's ``config`` with ``"auto"`` for each setting that follows the reward
    scale (``auto[name]`` True), and with an ``"auto"`` epsilon, its factor."""
    config.update({name: AUTO for name, on in auto.items() if on and name in config})
    if auto["epsilon"]:
        config["epsilon_per_scale"] = epsilon_per_scale
    return config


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


def with_prefix(prefix: str, state: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``state``'s entries with ``prefix`` added to every key (one part of a state dict)."""
    return {prefix + key: value for key, value in state.items()}


def part(prefix: str, state: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The entries of ``state`` whose key starts with ``prefix``, the prefix removed."""
    return {key[len(prefix) :]: value for key, value in state.items() if key.startswith(prefix)}


def check_keys(state: Mapping[str, np.ndarray], expected: Iterable[str]) -> None:
    """ValueError naming the arrays that are missing from ``state`` or not expected.

    ``expected``: the keys of the agent's own ``state_dict()`` (a state dict's keys
    depend only on the agent's kind, never on what it learned).
    """
    expected = set(expected)
    missing = sorted(expected - set(state))
    if missing:
        raise ValueError(f"agent state lacks the array(s) {', '.join(map(repr, missing))}")
    unexpected = sorted(set(state) - expected)
    if unexpected:
        raise ValueError(f"agent state has unexpected array(s) {', '.join(map(repr, unexpected))}")


def check_potential(shaping: PotentialShaping | None, state: Mapping[str, np.ndarray]) -> None:
    """ValueError unless ``state``'s potential is this agent's (or both have none)."""
    if shaping is None:
        return
    assert shaping.table is not None  # tabulated at construction
    if not np.array_equal(np.asarray(state["potential"]), shaping.table):
        raise ValueError("the state's potential is not this agent's")
