"""The exploration interface shared by all action-selection strategies."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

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
    * ``get_config()`` returns its parameters as constructor keyword arguments
      (plain floats, e.g. ``{"tau": 0.02}``); ``state_dict()`` / ``load_state_dict(d)``
      save and restore its counters (arrays). Together they are what an agent saves.
    """

    def select(self, q_row: FloatArray, state: int, rng: np.random.Generator) -> int: ...

    def record(self, state: int, action: int) -> None: ...

    def probabilities(self, q: FloatArray) -> FloatArray: ...

    def get_config(self) -> dict[str, Any]: ...

    def state_dict(self) -> dict[str, np.ndarray]: ...

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None: ...


class WithoutCounters:
    """What a strategy that keeps no counters shares (a mixin): nothing to record, to
    save or to restore."""

    def record(self, state: int, action: int) -> None:
        """Nothing to count."""

    def state_dict(self) -> dict[str, np.ndarray]:
        return {}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Nothing to restore."""
