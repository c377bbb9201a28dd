"""Shared pieces of the agents: action selection (:class:`ExploringAgent`), building the
explorer and the shaping, state-dict helpers."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, ClassVar

import numpy as np

from qorl._types import FloatArray
from qorl._validation import check_experience, check_index, check_real, check_tau
from qorl.agents.base import Agent
from qorl.agents.scale_free import (
    AUTO,
    FollowsRewardScale,
    Optimism,
    RewardScale,
    auto_or,
    scale_state,
    untried_values,
)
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


class ExploringAgent(FollowsRewardScale, Agent):
    """What every agent built of a Q table and an exploration strategy shares.

    Action selection: ``act(s)`` draws ``a = explorer.select(q[s], s, rng)`` (the
    explorer's draws from :attr:`rng`, nothing else) and then records it as
    :meth:`record_action` does: the explorer records (s, a) (one time step of directed
    exploration's m and n), the step counter advances, and :meth:`_recorded` runs (a
    model-based agent's planner promotes (s, a)). ``greedy_action`` and
    ``action_probabilities`` read the same ``q``.

    Learning: :meth:`_experience` is the common head of ``observe`` (checked once; the
    reward seen by the ``"auto"`` settings, then transformed by the potential);
    :meth:`_rescale` sets the explorer's ``"auto"`` tau and epsilon from the reward
    scale, with the class's :attr:`tau_per_scale`.

    Subclasses set, in their constructor, ``n_states``, ``n_actions``, ``rng``,
    ``explorer``, ``auto``, ``shaping``, ``epsilon_per_scale``, ``reward_scale``,
    ``_optimism``, ``_steps = 0``, and provide ``q``.
    """

    #: The factor of an ``"auto"`` temperature: tau = tau_per_scale * S.
    tau_per_scale: ClassVar[float]

    explorer: Exploration
    shaping: PotentialShaping | None
    epsilon_per_scale: float
    _steps: int

    def act(self, state: int) -> int:
        s = check_index("state", state, self.n_states)
        a = self.explorer.select(self.q[s], s, self.rng)
        self._record(s, a)
        return a

    def record_action(self, state: int, action: int) -> None:
        self._record(
            check_index("state", state, self.n_states),
            check_index("action", action, self.n_actions),
        )

    def _record(self, s: int, a: int) -> None:
        self.explorer.record(s, a)
        self._steps += 1
        self._recorded(s, a)

    def _recorded(self, s: int, a: int) -> None:
        """(s, a) was just taken (checked indices): the agent's own side effect."""

    def action_probabilities(self) -> FloatArray:
        return self.explorer.probabilities(self.q)

    def greedy_action(self, state: int) -> int:
        return greedy(self.q[check_index("state", state, self.n_states)])

    @property
    def steps(self) -> int:
        return self._steps

    def _experience(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> tuple[int, int, float, int, bool]:
        """The checked experience, its reward seen by the ``"auto"`` settings, then
        transformed to r + gamma Phi(s') - Phi(s) if a potential is set."""
        s, a, r, s2, term = check_experience(
            self.n_states, self.n_actions, state, action, reward, next_state, terminated
        )
        if any(self.auto.values()):
            self._see_reward(r)
        if self.shaping is not None:
            r = self.shaping.transform(r, s, s2, term)
        return s, a, r, s2, term

    def _rescale(self) -> None:
        rescale_explorer(
            self.explorer, self.reward_scale, self.auto, self.tau_per_scale, self.epsilon_per_scale
        )

    def _untried_values(self, value: float) -> float | np.ndarray:
        """Q of an untried pair for the optimistic ``value`` (shaped: max(value - Phi(s),
        0) per state)."""
        return untried_values(value, None if self.shaping is None else self.shaping.table)

    def _potential_state(self) -> dict[str, np.ndarray]:
        """The tabulated potential, if any, as a state-dict entry."""
        if self.shaping is None:
            return {}
        assert self.shaping.table is not None  # tabulated at construction
        return {"potential": self.shaping.table.copy()}

    def _scale_state(self) -> dict[str, np.ndarray]:
        """The reward scale and optimism, if any setting is ``"auto"``, as a state-dict entry."""
        if not any(self.auto.values()):
            return {}
        return {"reward_scale": scale_state(self.reward_scale, self._optimism)}

    def _check_state(self, state: Mapping[str, np.ndarray]) -> None:
        """ValueError unless ``state`` has this agent's keys and potential."""
        check_keys(state, self.state_dict())
        check_potential(self.shaping, state)

    def _load_scale(self, scale: RewardScale, optimism: Optimism) -> None:
        """Take the loaded reward scale and optimism, and the ``"auto"`` settings they give."""
        self.reward_scale, self._optimism = scale, optimism
        if any(self.auto.values()):
            self._rescale()
