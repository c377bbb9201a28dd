"""The exploration interface shared by all action-selection strategies."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from qorl._types import FloatArray


@runtime_checkable
class Exploration(Protocol):
    """An action-selection strategy.

    Contract
    --------
    * ``select(q_row, state, rng)`` returns an action for ``state`` given its Q values
      ``q_row`` (1-D float64), drawing randomness only from ``rng``. No side effects.
    * ``record(state, action)`` tells the strategy that ``action`` was executed in
      ``state``; it counts one real time step (directed exploration's counters).
    * ``probabilities(q)`` returns, for a whole ``(n_states, n_actions)`` Q table, the
      distribution ``select`` draws from in each state right now, as a new
      ``(n_states, n_actions)`` array (a frozen snapshot of the behaviour policy).
    * ``state_dict()`` / ``load_state_dict(d)`` save and restore its counters.
    """

    def select(self, q_row: FloatArray, state: int, rng: np.random.Generator) -> int: ...

    def record(self, state: int, action: int) -> None: ...

    def probabilities(self, q: FloatArray) -> FloatArray: ...

    def state_dict(self) -> dict[str, np.ndarray]: ...

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None: ...


def check_tau(tau: object) -> float:
    """Return tau as a float if tau > 0 (inf allowed: uniform), else raise ValueError."""
    if isinstance(tau, bool) or not isinstance(tau, (int, float, np.integer, np.floating)):
        raise ValueError(f"tau must be a number > 0, got {tau!r}")
    t = float(tau)
    if not t > 0.0:  # also rejects NaN
        raise ValueError(f"tau must be a number > 0, got {tau!r}")
    return t


def check_q_table(q: object) -> FloatArray:
    """Return q as a 2-D float64 array of finite values, else raise ValueError."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(
            f"q must be a non-empty (n_states, n_actions) array, got shape {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise ValueError("q must be finite everywhere")
    return np.ascontiguousarray(arr)


def check_q_row(q_row: object) -> FloatArray:
    """Return q_row as a 1-D float64 array of finite values, else raise ValueError."""
    arr = np.asarray(q_row, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"q_row must be a non-empty 1-D array, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"q_row must be finite, got {arr!r}")
    return arr
