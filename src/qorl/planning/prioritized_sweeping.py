"""Parallel anytime Prioritized Sweeping: the paper's Algorithm 1 (SPEC 3.2).

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Algorithm 1;
Prioritized Sweeping after Moore & Atkeson (1993) and Peng & Williams (1993).
"""

from __future__ import annotations

import time

import numpy as np

from qorl._types import FloatArray, Int32Array
from qorl._validation import check_budget, check_index, check_real
from qorl.model.tabular import ModelView
from qorl.planning import DEADLINE_CHUNK
from qorl.planning import _kernels as k
from qorl.planning.base import Planner


class PrioritizedSweeping(Planner):
    r"""Anytime Prioritized Sweeping on a :class:`~qorl.model.tabular.TabularModel`.

    Each step pops the pair (sp, ap) of highest priority from an indexed max-heap
    and does one full expected backup

        Q(sp, ap) <- sum_s' p(s'|sp,ap) [ r(sp,ap,s') + gamma max_a' Q(s',a') ],
        delta = |Q_new(sp, ap) - Q_old(sp, ap)|.

    If the value change must be propagated (below), every predecessor (s~, a~) of sp
    (a pair with a non-terminal record leading to sp) is promoted to priority
    P = p(sp|s~,a~) * change when P > 0 and it is not queued or P exceeds its
    current priority (increase-key).

    Propagation rule
    ----------------
    The paper propagates when ``Q(sp,ap) == max_a Q(sp,a) and delta > theta``, with
    change = delta. That max-condition alone can skip a needed propagation: if ap
    held the max before the backup and dropped below another action, V(sp) changed
    but the condition is false, and the predecessors keep stale values forever.
    Small sub-theta changes of V(sp) can also add up. The fix: the planner keeps
    ``V_ref(sp)``, the value of V(sp) when it was last propagated (initially
    max_a q_init(sp, a)), and when the paper's condition is false it still propagates if
    ``|V(sp) - V_ref(sp)| > theta``, with change = |V(sp) - V_ref(sp)|. Whenever a
    propagation happens V_ref(sp) is set to V(sp). Every propagation of the paper's
    rule happens unchanged (with the paper's priority); the extra ones happen only
    when V(sp) really moved by more than theta since its predecessors were last told.

    Convergence bound
    -----------------
    After every backup |V(s) - V_ref(s)| <= theta for all s (else it propagates).
    When the queue is empty, every observed pair (s, a) was backed up after the last
    propagation of each of its successors s' (that propagation queued it), so since
    its last backup each V(s') moved by at most 2 theta (both ends lie within theta
    of the same V_ref(s')). Its Bellman residual is therefore
    |T Q(s, a) - Q(s, a)| <= 2 gamma theta, and for gamma < 1

        || Q - Q* ||_inf <= 2 gamma theta / (1 - gamma),

    where Q* is the fixed point of the model's Bellman operator (unobserved pairs stay
    at their initial q_init). This needs every observed pair to have been backed up since
    its model last changed: the constructor queues all pairs already in the model,
    and whoever updates the model must call :meth:`promote` for the updated pair
    (the agents do).

    Parameters
    ----------
    model:
        The learned model; the planner reads it (through
        :meth:`~qorl.model.tabular.TabularModel.view`) at every :meth:`plan` call.
    gamma:
        Discount factor in [0, 1] (default :data:`qorl._validation.DEFAULT_GAMMA`,
        0.99; the paper: 0.95).
    theta:
        Priority threshold >= 0 (default :data:`qorl.planning.DEFAULT_THETA`, the
        paper's 1e-4). With theta = 0 or gamma = 1 an unbudgeted ``plan()`` need not
        terminate; pass a budget or a deadline.
    q_init:
        Initial Q: a scalar (default :data:`qorl.planning.DEFAULT_Q_INIT`, 0, as the
        paper implies), a per-state array or a full table (see
        :func:`qorl._validation.check_q_init`). Never-tried pairs keep it; the bound
        below then holds with Q* computed from the same values.

    Attributes
    ----------
    q:
        ``(n_states, n_actions)`` float64 Q table (read-only view), initially 0.
    updates:
        Cumulative number of full expected backups.
    """

    _optimism_planned = True

    def _init_search(self) -> None:
        """The priority queue, with every pair already observed."""
        n_s, n_a = self.model.n_states, self.model.n_actions
        self._v_ref: FloatArray = self._v.copy()
        self._heap_sa: Int32Array = np.zeros(n_s * n_a, dtype=np.int32)
        self._heap_key: FloatArray = np.zeros(n_s * n_a, dtype=np.float64)
        self._pos: Int32Array = np.full(n_s * n_a, -1, dtype=np.int32)
        self._sa_key: FloatArray = np.zeros(n_s * n_a, dtype=np.float64)
        self._size = np.zeros(1, dtype=np.int64)
        self._bonus: FloatArray = np.zeros(n_s * n_a, dtype=np.float64)
        self._min_count = 1
        # queue every pair already observed, in first-seen order (equal keys form a heap)
        view = self.model.view()
        observed = view.observed[: view.n_observed]
        n_obs = observed.shape[0]
        self._heap_sa[:n_obs] = observed
        self._heap_key[:n_obs] = np.inf
        self._pos[observed] = np.arange(n_obs, dtype=np.int32)
        self._sa_key[observed] = np.inf
        self._size[0] = n_obs

    # ------------------------------------------------------------------ state
    @property
    def queue_length(self) -> int:
        """Number of pairs waiting in the priority queue."""
        return int(self._size[0])

    def priority(self, s: int, a: int) -> float | None:
        """The queued priority of (s, a) (``inf`` = promoted to the top), or None."""
        s = check_index("state", s, self.model.n_states)
        a = check_index("action", a, self.model.n_actions)
        i = int(self._pos[s * self.model.n_actions + a])
        return None if i < 0 else float(self._heap_key[i])

    # --------------------------------------------------------------- planning
    def promote(self, s: int, a: int) -> None:
        """Put (s, a) at the very top of the queue (priority +inf, ahead of equals)."""
        s = check_index("state", s, self.model.n_states)
        a = check_index("action", a, self.model.n_actions)
        k.promote(
            self._heap_sa,
            self._heap_key,
            self._pos,
            self._sa_key,
            self._size,
            s * self.model.n_actions + a,
            np.inf,
            True,
        )

    # ------------------------------------------------------ planned optimism
    def bonus(self, s: int, a: int) -> float:
        """The exploration bonus added to every backup of (s, a) (0 unless set)."""
        s = check_index("state", s, self.model.n_states)
        a = check_index("action", a, self.model.n_actions)
        return float(self._bonus[s * self.model.n_actions + a])

    def set_bonus(self, s: int, a: int, value: float) -> None:
        """Add ``value`` (finite, >= 0) to every backup of (s, a) from now on:

            Q(s, a) <- sum_s' p(s'|s,a) [ r(s,a,s') + gamma max_a' Q(s',a') ] + value,

        MBIE-EB's beta / sqrt(n(s, a)) (Strehl & Littman 2008) when the agent sets it
        at each observation. Only (s, a)'s backup changes, so promoting (s, a) is all
        the queue needs (the agents promote the observed pair anyway): its backup then
        carries the change to every predecessor, as any other value change.
        """
        s = check_index("state", s, self.model.n_states)
        a = check_index("action", a, self.model.n_actions)
        self._bonus[s * self.model.n_actions + a] = check_real("bonus", value, low=0.0, finite=True)

    def _unobserved_q_changed(self, m: ModelView) -> None:
        """Every observed pair is promoted to the top of the queue (in first-seen order),
        so the next backups carry the new values of untried actions to everything that
        leads to them; the convergence bound then holds with Q* computed from these
        values."""
        for sa in m.observed[: m.n_observed]:
            k.promote(
                self._heap_sa, self._heap_key, self._pos, self._sa_key, self._size,
                int(sa), np.inf, True,
            )  # fmt: skip

    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int:
        """Back up pairs in priority order until the budget, the deadline or an empty queue.

        ``max_updates``: at most this many backups (None: no limit). ``deadline``: a
        ``time.perf_counter()`` value; the clock is checked before every chunk of
        :data:`~qorl.planning.DEADLINE_CHUNK` backups, so a deadline already
        past gives 0 backups. Returns the number of backups done; the next call
        continues with the remaining queue.
        """
        budget, stop_at = check_budget(max_updates, deadline)
        m = self.model.view()
        args = (
            self._q,
            self._v,
            self._v_ref,
            self._heap_sa,
            self._heap_key,
            self._pos,
            self._sa_key,
            self._size,
            m.edges,
            m.sa_count,
            m.sa_reward_sum,
            m.succ_head,
            m.pred_head,
            m.pred_ptr,
            m.pred_sa,
            m.pred_prob,
            self.gamma,
            self.theta,
        )
        optimism = (self._bonus, self._min_count)
        done = 0
        if stop_at is None:
            done = k.prioritized_sweeping(*args, budget, *optimism)
        else:
            while done < budget and self._size[0] > 0 and time.perf_counter() < stop_at:
                chunk = min(DEADLINE_CHUNK, budget - done)
                done += k.prioritized_sweeping(*args, chunk, *optimism)
        self._updates += done
        return done

    # ------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, np.ndarray]:
        """Arrays that, with the model, let a planner continue exactly."""
        size = self.queue_length
        return {
            "q": self._q.copy(),
            "v_ref": self._v_ref.copy(),
            "heap_sa": self._heap_sa[:size].copy(),
            "heap_key": self._heap_key[:size].copy(),
            "updates": np.array([self._updates], dtype=np.int64),
        }

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` output (ValueError if it does not fit this planner)."""
        n_s, n_a = self.model.n_states, self.model.n_actions
        q = np.asarray(state["q"], dtype=np.float64)
        v_ref = np.asarray(state["v_ref"], dtype=np.float64)
        heap_sa = np.asarray(state["heap_sa"])
        heap_key = np.asarray(state["heap_key"], dtype=np.float64)
        if (
            q.shape != (n_s, n_a)
            or v_ref.shape != (n_s,)
            or heap_sa.ndim != 1
            or heap_key.shape != heap_sa.shape
        ):
            raise ValueError("planner state has the wrong shapes")
        if heap_sa.size and (
            heap_sa.min() < 0
            or heap_sa.max() >= n_s * n_a
            or np.unique(heap_sa).size != heap_sa.size
        ):
            raise ValueError("planner state has an invalid priority queue")
        parents = (np.arange(1, heap_key.size) - 1) // 4  # the queue is a 4-ary heap
        if not ((heap_key > 0).all() and (heap_key[parents] >= heap_key[1:]).all()):
            raise ValueError("planner state has an invalid priority queue")
        if not (np.isfinite(q).all() and np.isfinite(v_ref).all()):
            raise ValueError("planner state holds non-finite values")
        updates = np.asarray(state["updates"])
        if updates.shape != (1,) or updates.dtype.kind not in "iu" or int(updates[0]) < 0:
            raise ValueError(f"planner state has an invalid update count {updates!r}")
        self._q[:] = q
        self._v[:] = q.max(axis=1)
        self._v_ref[:] = v_ref
        size = heap_sa.size
        self._heap_sa[:size] = heap_sa
        self._heap_key[:size] = heap_key
        self._pos[:] = -1
        self._pos[heap_sa] = np.arange(size, dtype=np.int32)
        self._sa_key[:] = 0.0
        self._sa_key[heap_sa] = heap_key
        self._size[0] = size
        self._updates = int(updates[0])

    def __repr__(self) -> str:
        return (
            f"PrioritizedSweeping(gamma={self.gamma}, theta={self.theta}, "
            f"queue_length={self.queue_length}, updates={self._updates})"
        )
