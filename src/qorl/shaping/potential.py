"""Potential-based reward shaping: the paper's transformed reward (SPEC 3.4).

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Sec. III-D;
Ng, Harada & Russell (1999), "Policy invariance under reward transformations":

    r'(s, a, s') = r(s, a, s') + F(s, s'),   F(s, s') = gamma * Phi(s') - Phi(s),

with Phi(terminal) = 0, which leaves the optimal policy unchanged.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from qorl._types import FloatArray
from qorl._validation import (
    DEFAULT_GAMMA,
    MAX_ABS_REWARD,
    check_bounded_array,
    check_gamma,
    check_index,
    check_real,
)

#: A potential: one value per state, or a function of the state.
Potential = FloatArray | Callable[[int], float]


def _check_phi(name: str, value: object) -> float:
    """A potential value: finite, within MAX_ABS_REWARD (so F stays finite)."""
    return check_real(name, value, low=-MAX_ABS_REWARD, high=MAX_ABS_REWARD, finite=True)


def _term(phi_s: float, phi_s_next: float, gamma: float) -> float:
    """F = gamma * Phi(s') - Phi(s) (phi_s_next already 0 for a terminal s')."""
    return gamma * phi_s_next - phi_s


def shaping_term(phi_s: float, phi_s_next: float, gamma: float, terminated: bool) -> float:
    """F = gamma * Phi(s') - Phi(s), with Phi(s') taken as 0 if s' is terminal.

    ``terminated`` means s' is terminal; a time-limit truncation is not (there the
    episode is cut, s' keeps its potential).
    """
    phi_s = _check_phi("phi_s", phi_s)
    phi_s_next = _check_phi("phi_s_next", phi_s_next)
    gamma = check_gamma(gamma)
    return _term(phi_s, 0.0 if terminated else phi_s_next, gamma)


class PotentialShaping:
    """The transformed reward r + gamma * Phi(s') - Phi(s) for a fixed potential Phi.

    Parameters
    ----------
    potential:
        Phi as an array with one finite value per state, or a callable
        ``state -> float``; every value within
        :data:`~qorl._validation.MAX_ABS_REWARD`. For CupFinder, SPEC 4:
        Phi(s) = 6 - |x| - y if the target is seen in cell (x, y), else 0.
    gamma:
        The discount of the task (default :data:`qorl._validation.DEFAULT_GAMMA`, 0.99;
        the paper: 0.95); shaping preserves optimal policies only with the same gamma as
        the learner.
    """

    def __init__(self, potential: Potential, gamma: float = DEFAULT_GAMMA) -> None:
        self.gamma = check_gamma(gamma)
        if callable(potential):
            self._fn: Callable[[int], float] | None = potential
            self._table: FloatArray | None = None
        else:
            table = np.asarray(potential, dtype=np.float64)
            if table.ndim != 1 or table.size == 0:
                raise ValueError(
                    f"potential must be a 1-D array (one value per state) or a callable, "
                    f"got shape {table.shape}"
                )
            self._fn = None
            self._table = check_bounded_array("potential", table).copy()

    @property
    def table(self) -> FloatArray | None:
        """Phi as an array, or None if it was given as a callable."""
        return self._table

    def as_array(self, n_states: int) -> FloatArray:
        """Phi(s) for s = 0 .. n_states-1 (evaluates a callable once per state)."""
        if self._table is not None:
            if self._table.shape[0] != n_states:
                raise ValueError(
                    f"potential has {self._table.shape[0]} values, expected n_states = {n_states}"
                )
            return self._table.copy()
        return np.array([self.phi(s) for s in range(n_states)], dtype=np.float64)

    def phi(self, state: int) -> float:
        """Phi(state)."""
        if self._table is not None:
            state = check_index("state", state, self._table.shape[0])
            return float(self._table[state])
        assert self._fn is not None
        return _check_phi(f"potential({state!r})", self._fn(state))

    def term(self, state: int, next_state: int, terminated: bool) -> float:
        """F(s, s') = gamma * Phi(s') - Phi(s), with Phi(terminal) = 0."""
        phi_next = 0.0 if terminated else self.phi(next_state)
        return _term(self.phi(state), phi_next, self.gamma)

    def transform(self, reward: float, state: int, next_state: int, terminated: bool) -> float:
        """The transformed reward r + F(s, s')."""
        return float(reward) + self.term(state, next_state, terminated)

    def __repr__(self) -> str:
        kind = "callable" if self._table is None else f"array[{self._table.shape[0]}]"
        return f"PotentialShaping({kind}, gamma={self.gamma})"
