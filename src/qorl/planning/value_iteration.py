"""Anytime value iteration on the learned model: the paper's "Dyna" baseline (SPEC 3.1).

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Sec. III;
Dyna after Sutton (1990), here with full expected backups as in the paper.
"""

from __future__ import annotations

import time

import numpy as np

from qorl._validation import check_budget
from qorl.model.tabular import ModelView
from qorl.planning import DEADLINE_CHUNK
from qorl.planning import _kernels as k
from qorl.planning.base import Planner


class ValueIteration(Planner):
    r"""Sweeps of full expected backups over all observed pairs, resumable at any backup.

    One sweep backs up every observed (s, a) once, in the order they were first
    observed, in place (Gauss-Seidel):

        Q(s, a) <- sum_s' p(s'|s,a) [ r(s,a,s') + gamma max_a' Q(s',a') ]

    (terminal records contribute their reward only). ``plan`` may stop after any
    backup and the next call resumes mid-sweep. The planner is *converged* after a
    complete sweep, done entirely on one model version, whose largest change was
    at most ``theta``; then ``plan`` does nothing until the model changes (its
    ``version`` increases).

    Convergence bound
    -----------------
    In a converged sweep every Q entry changed at most once, by at most theta, so
    each pair's residual after the sweep is |T Q(s, a) - Q(s, a)| <= gamma theta, and
    for gamma < 1

        || Q - Q* ||_inf <= gamma theta / (1 - gamma),

    with Q* the fixed point of the model's Bellman operator (unobserved pairs at q_init).

    Parameters
    ----------
    model:
        The learned model; read (through
        :meth:`~qorl.model.tabular.TabularModel.view`) at every :meth:`plan` call.
    gamma:
        Discount factor in [0, 1] (default :data:`qorl._validation.DEFAULT_GAMMA`,
        0.99; the paper: 0.95).
    theta:
        Convergence threshold >= 0 on the largest change of a sweep (default
        :data:`qorl.planning.DEFAULT_THETA`, the paper's PS threshold 1e-4). theta = 0
        means "until a sweep changes nothing"; with gamma = 1 an unbudgeted ``plan()``
        need not terminate.
    q_init:
        Initial Q: a scalar (default :data:`qorl.planning.DEFAULT_Q_INIT`, 0), a
        per-state array or a full table (see :func:`qorl._validation.check_q_init`);
        never-tried pairs keep it.
    """

    def _init_search(self) -> None:
        self._pos = 0  # next index into model.observed
        self._sweep_max = 0.0  # largest change in the current sweep so far
        self._sweep_version = -1  # model version the current sweep started on
        self._converged_version = -1

    @property
    def converged(self) -> bool:
        """True if a clean sweep on the current model changed no entry by more than theta."""
        return self._converged_version == self.model.version

    def _unobserved_q_changed(self, m: ModelView) -> None:
        """No longer converged: it converges again only after a full clean sweep that
        includes the new values."""
        self._converged_version = -1
        self._sweep_version = -1  # the sweep under way no longer counts as clean

    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int:
        """Continue sweeping until the budget, the deadline or convergence; return backups done.

        ``deadline`` is a ``time.perf_counter()`` value, checked before every chunk of
        :data:`~qorl.planning.DEADLINE_CHUNK` backups.
        """
        budget, stop_at = check_budget(max_updates, deadline)
        m = self.model.view()  # the model does not change during plan
        done = 0
        while done < budget and self._converged_version != m.version:
            if stop_at is not None and time.perf_counter() >= stop_at:
                break
            n_obs = m.n_observed
            if n_obs == 0:
                self._converged_version = m.version
                break
            if self._pos == 0:
                self._sweep_version = m.version
                self._sweep_max = 0.0
            count = min(budget - done, n_obs - self._pos)
            if stop_at is not None:
                count = min(count, DEADLINE_CHUNK)
            change = k.value_iteration_chunk(
                self._q,
                self._v,
                m.observed,
                self._pos,
                count,
                m.edges,
                m.sa_count,
                m.sa_reward_sum,
                m.succ_head,
                self.gamma,
            )
            done += count
            self._pos += count
            self._sweep_max = max(self._sweep_max, change)
            if self._pos >= n_obs:
                self._pos = 0
                if self._sweep_max <= self.theta and self._sweep_version == m.version:
                    self._converged_version = m.version
        self._updates += done
        return done

    # ------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, np.ndarray]:
        """Arrays that, with the model, let a planner continue exactly."""
        return {
            "q": self._q.copy(),
            "counters": np.array(
                [self._pos, self._sweep_version, self._converged_version, self._updates],
                dtype=np.int64,
            ),
            "sweep_max": np.array([self._sweep_max], dtype=np.float64),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` output (ValueError if it does not fit this planner)."""
        q = np.asarray(state["q"], dtype=np.float64)
        counters = np.asarray(state["counters"]).reshape(-1)
        sweep_max = np.asarray(state["sweep_max"], dtype=np.float64).reshape(-1)
        if q.shape != self._q.shape or counters.shape != (4,) or sweep_max.shape != (1,):
            raise ValueError("planner state has the wrong shapes")
        if not np.isfinite(q).all() or not 0 <= counters[0] <= self.model.n_observed:
            raise ValueError("planner state is inconsistent with the model")
        if (
            counters[3] < 0
            or min(counters[1], counters[2]) < -1
            or not (sweep_max[0] >= 0.0 and np.isfinite(sweep_max[0]))
        ):
            raise ValueError(
                f"planner state has invalid counters {counters.tolist()} or sweep_max "
                f"{sweep_max[0]!r}"
            )
        self._q[:] = q
        self._v[:] = q.max(axis=1)
        self._pos = int(counters[0])
        self._sweep_version = int(counters[1])
        self._converged_version = int(counters[2])
        self._updates = int(counters[3])
        self._sweep_max = float(sweep_max[0])

    def __repr__(self) -> str:
        return f"ValueIteration(gamma={self.gamma}, theta={self.theta}, updates={self._updates})"
