"""epsilon-greedy exploration (not used by the paper; for comparison and tests)."""

from __future__ import annotations

from typing import Any

import numpy as np

from qorl._types import FloatArray
from qorl._validation import check_q_table, check_real
from qorl.exploration.base import WithoutCounters


class EpsilonGreedy(WithoutCounters):
    """With probability epsilon a uniformly random action, else argmax_a Q(s, a).

    Ties in the argmax go to the lowest index. Each :meth:`select` draws one
    ``rng.random()`` and, when exploring, one ``rng.integers``.

    Parameters
    ----------
    epsilon:
        Exploration probability in [0, 1].
    """

    def __init__(self, epsilon: float) -> None:
        self.epsilon = check_real("epsilon", epsilon, low=0.0, high=1.0)

    def select(self, q_row: FloatArray, state: int, rng: np.random.Generator) -> int:
        """Random action with probability epsilon, else the greedy one."""
        if rng.random() < self.epsilon:
            return int(rng.integers(q_row.shape[0]))
        return int(np.argmax(q_row))

    def probabilities(self, q: FloatArray) -> FloatArray:
        """epsilon / n_actions everywhere, plus 1 - epsilon on the greedy action (a new array)."""
        values = check_q_table(q)
        out = np.full(values.shape, self.epsilon / values.shape[1])
        out[np.arange(values.shape[0]), np.argmax(values, axis=1)] += 1.0 - self.epsilon
        return out

    def get_config(self) -> dict[str, Any]:
        return {"epsilon": self.epsilon}

    def __repr__(self) -> str:
        return f"EpsilonGreedy(epsilon={self.epsilon})"
