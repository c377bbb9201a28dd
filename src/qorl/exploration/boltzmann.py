"""Boltzmann (softmax) exploration, numerically stable for any tau > 0 (SPEC 3.3).

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Sec. III-C:
p(a | s) = exp(Q(s, a) / tau) / sum_b exp(Q(s, b) / tau).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qorl._types import FloatArray
from qorl._validation import check_q_row, check_q_table, check_tau
from qorl.exploration import DEFAULT_TAU
from qorl.exploration import _kernels as k
from qorl.exploration.base import WithoutCounters


def boltzmann_probabilities(q_row: FloatArray, tau: float) -> FloatArray:
    """p(a) = exp(Q(a) / tau) / sum_b exp(Q(b) / tau), computed as exp((Q - max Q) / tau).

    Subtracting the max makes the largest weight exactly 1, so there is no overflow
    for any value scale and no 0/0 for tiny tau (the greedy actions share all the
    mass); tau = inf gives the uniform distribution.
    """
    values = check_q_row(q_row)
    t = check_tau(tau)
    out = np.empty_like(values)
    k.boltzmann_into(values, t, out)
    return out


class BoltzmannExploration(WithoutCounters):
    """Undirected Boltzmann exploration over Q (used by Q-learning, Dyna and PS).

    Parameters
    ----------
    tau:
        Temperature > 0 (default :data:`qorl.exploration.DEFAULT_TAU`, 0.02; the
        paper gives none).

    Each :meth:`select` draws exactly one ``rng.random()``.
    """

    def __init__(self, tau: float = DEFAULT_TAU) -> None:
        self.tau = check_tau(tau)

    def select(self, q_row: FloatArray, state: int, rng: np.random.Generator) -> int:
        """Sample a ~ p(a | s) from the Boltzmann distribution over ``q_row``.

        The hot path: ``q_row`` must be a finite float64 1-D array (not checked here).
        """
        return int(k.boltzmann_sample(q_row, self.tau, rng.random()))

    def probabilities(self, q: FloatArray) -> FloatArray:
        """p(a | s) = exp(Q(s, a) / tau) / sum_b exp(Q(s, b) / tau) for every s (a new array)."""
        values = check_q_table(q)
        out = np.empty_like(values)
        k.boltzmann_table(values, self.tau, out)
        return out

    def get_config(self) -> dict[str, Any]:
        return {"tau": self.tau}

    def __repr__(self) -> str:
        return f"BoltzmannExploration(tau={self.tau})"
