"""Directed exploration: Boltzmann over Q plus a recency/frequency bonus (SPEC 3.3).

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Sec. III-C:

    Q_E(s, a) = Q(s, a) + epsilon * sqrt( m(s, a) / n(s, a) ),
    p(a | s) proportional to exp( Q_E(s, a) / tau ),

m(s, a) = time steps since a was last tried in s, n(s, a) = times a was tried in s;
n(s, a) = 0 is replaced by the constant nu. Paper: epsilon = 0.02, nu = 0.1.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qorl._types import FloatArray, IntArray
from qorl._validation import (
    check_index,
    check_positive_int,
    check_q_table,
    check_real,
    check_tau,
)
from qorl.exploration import DEFAULT_EPSILON, DEFAULT_NU, DEFAULT_TAU
from qorl.exploration import _kernels as k


class DirectedExploration:
    """Directed exploration with the paper's bonus epsilon * sqrt(m / n).

    Time steps are counted by :meth:`record` (one per executed action). At step t
    (t actions executed so far):

    * m(s, a) = t - t_last(s, a) if a was last tried in s at step t_last;
    * before a was ever tried in s, m(s, a) = t, the steps since the start of the
      run (SPEC 3.3, a chosen default);
    * n(s, a) = number of times a was tried in s, replaced by nu when it is 0.

    Example: n = [2, 0], t = 10, a=0 last tried at step 6: bonus = epsilon*sqrt(4/2)
    for a=0 and epsilon*sqrt(10/nu) for a=1.

    Parameters
    ----------
    n_states, n_actions:
        Sizes of the discrete spaces.
    epsilon:
        Bonus scale >= 0 (default :data:`qorl.exploration.DEFAULT_EPSILON`, the
        paper's 0.02).
    nu:
        Stand-in for n = 0, in (0, 1) (default :data:`qorl.exploration.DEFAULT_NU`,
        the paper's 0.1; 0 would make the bonus infinite).
    tau:
        Boltzmann temperature > 0 (default :data:`qorl.exploration.DEFAULT_TAU`, 0.02,
        from a sweep; the paper gives no value).

    Each :meth:`select` draws exactly one ``rng.random()``.
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        epsilon: float = DEFAULT_EPSILON,
        nu: float = DEFAULT_NU,
        tau: float = DEFAULT_TAU,
    ) -> None:
        self.n_states = check_positive_int("n_states", n_states)
        self.n_actions = check_positive_int("n_actions", n_actions)
        self.epsilon = check_real("epsilon", epsilon, low=0.0, finite=True)
        self.nu = check_real("nu", nu, low=0.0, high=1.0, low_open=True, high_open=True)
        self.tau = check_tau(tau)
        self.counts: IntArray = np.zeros((self.n_states, self.n_actions), dtype=np.int64)
        self.last_tried: IntArray = np.full((self.n_states, self.n_actions), -1, dtype=np.int64)
        self.step = 0
        self._buf: FloatArray = np.empty(self.n_actions, dtype=np.float64)

    def exploration_values(self, q_row: FloatArray, state: int) -> FloatArray:
        """Q_E(s, .) = Q(s, .) + epsilon * sqrt(m(s, .) / n(s, .)) (a new array)."""
        state = check_index("state", state, self.n_states)
        q = np.asarray(q_row, dtype=np.float64)
        if q.shape != (self.n_actions,):
            raise ValueError(f"q_row must have shape ({self.n_actions},), got {q.shape}")
        out = np.empty(self.n_actions, dtype=np.float64)
        k.directed_values(
            q, self.counts[state], self.last_tried[state], self.step, self.epsilon, self.nu, out
        )
        return out

    def select(self, q_row: FloatArray, state: int, rng: np.random.Generator) -> int:
        """Sample a from the Boltzmann distribution over Q_E(s, .).

        The hot path: ``q_row`` (float64, length n_actions) and ``state`` are not
        checked here; the agents check ``state``.
        """
        k.directed_values(
            q_row,
            self.counts[state],
            self.last_tried[state],
            self.step,
            self.epsilon,
            self.nu,
            self._buf,
        )
        return int(k.boltzmann_sample(self._buf, self.tau, rng.random()))

    def probabilities(self, q: FloatArray) -> FloatArray:
        """The distribution :meth:`select` draws from in every state now (a new array).

        Boltzmann over Q_E(s, .) with the current counters: a frozen snapshot (the
        recency m(s, a) stays at its value at this step).
        """
        values = check_q_table(q, (self.n_states, self.n_actions))
        out = np.empty_like(values)
        k.directed_table(
            values, self.counts, self.last_tried, self.step, self.epsilon, self.nu, self.tau, out
        )
        return out

    def record(self, state: int, action: int) -> None:
        """Count one executed action: n(s, a) += 1, last tried now, one more time step."""
        state = check_index("state", state, self.n_states)
        action = check_index("action", action, self.n_actions)
        self.counts[state, action] += 1
        self.last_tried[state, action] = self.step
        self.step += 1

    def get_config(self) -> dict[str, Any]:
        return {"tau": self.tau, "epsilon": self.epsilon, "nu": self.nu}

    def state_dict(self) -> dict[str, np.ndarray]:
        return {
            "counts": self.counts.copy(),
            "last_tried": self.last_tried.copy(),
            "step": np.array([self.step], dtype=np.int64),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        counts = np.asarray(state["counts"])
        last = np.asarray(state["last_tried"])
        step = np.asarray(state["step"]).reshape(-1)
        shape = (self.n_states, self.n_actions)
        if counts.shape != shape or last.shape != shape or step.shape != (1,):
            raise ValueError("exploration state has the wrong shapes")
        if (
            step[0] < 0
            or (counts < 0).any()
            or (last < -1).any()
            or (last >= step[0]).any()
            or ((counts == 0) != (last == -1)).any()
        ):
            raise ValueError("exploration state is inconsistent")
        self.counts[:] = counts
        self.last_tried[:] = last
        self.step = int(step[0])

    def __repr__(self) -> str:
        return (
            f"DirectedExploration(epsilon={self.epsilon}, nu={self.nu}, tau={self.tau}, "
            f"step={self.step})"
        )
