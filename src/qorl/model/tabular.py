"""The learned world model: maximum-likelihood transition counts and mean rewards.

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Sec. II-B/III
(Dyna, model learning): every real experience (s, a, r, s') updates

    n(s, a)            += 1
    n(s, a, s')        += 1
    p(s' | s, a)        = n(s, a, s') / n(s, a)
    r(s, a, s')         = mean of the rewards seen on (s, a, s')

``terminal`` is part of the transition key: (s, a, s', True) and (s, a, s', False)
are distinct records; a terminal record contributes its reward only (no future
value after it).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from qorl._types import BoolArray, FloatArray, Int32Array, IntArray, read_only
from qorl._validation import (
    check_bool_array,
    check_bounded_array,
    check_experience,
    check_index,
    check_index_array,
    check_nonnegative_int,
    check_positive_int,
)
from qorl.model import _kernels as k

#: Initial number of edge rows (grown by doubling).
_INITIAL_CAPACITY = 64

#: The arrays of :meth:`TabularModel.state_dict`.
_STATE_KEYS = (
    "edges",
    "edge_reward_sum",
    "succ_head",
    "pred_head",
    "sa_count",
    "sa_reward_sum",
    "observed",
    "pred_ptr",
    "pred_sa",
    "pred_prob",
    "edge_slot",
    "sizes",
    "version",
)


#: The model's twelve arrays, in the order the update kernel takes them.
_KernelArrays = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
]  # fmt: skip


class ModelView(NamedTuple):
    """What a planner may read of a :class:`TabularModel`: read-only arrays and sizes.

    :meth:`TabularModel.view` hands one out. The arrays are read-only views of the
    model's own storage, so they show its current counts, but the model reallocates
    them when it grows: a view is valid until the next update. Planners take a fresh
    one at every ``plan`` call and never touch the model's attributes. Layout of the
    arrays: :mod:`qorl.model._kernels`.
    """

    version: int
    """The model's :attr:`~TabularModel.version` when the view was taken."""
    n_observed: int
    """Number of observed state-action pairs: ``observed[:n_observed]`` is valid."""
    observed: Int32Array
    """Pair indices ``s * n_actions + a`` in the order they were first observed."""
    edges: Int32Array
    """One row per record (s, a, s', terminal); columns ``NEXT, SA, COUNT, TERM, SUCC, PRED``."""
    sa_count: IntArray
    """n(s, a) per pair."""
    sa_reward_sum: FloatArray
    """The sum of all rewards seen after (s, a)."""
    succ_head: Int32Array
    """First record of each pair's successor list, or -1."""
    pred_head: Int32Array
    """First record of each state's list of recent predecessor records, or -1."""
    pred_ptr: IntArray
    """CSR offsets of the predecessor snapshot, one per state plus one."""
    pred_sa: Int32Array
    """The pair of each snapshot slot."""
    pred_prob: FloatArray
    """p(s' | s, a) of each snapshot slot (kept current)."""


class TabularModel:
    """Maximum-likelihood tabular model of a finite MDP, learned from experience.

    Storage is sparse: one record ("edge") per distinct observed
    ``(s, a, s', terminal)``, kept in growable arrays (capacity doubling) with an
    intrusive linked list of the successors of each (s, a), and a predecessor index
    of the non-terminal records leading to each s' (a compressed snapshot plus a
    linked list of recent records, see :mod:`qorl.model._kernels`). Memory is
    ``O(n_states * n_actions + n_transitions)``: 48 bytes per record of capacity,
    24 per state-action pair, 12 per state; never ``n_states**2 * n_actions``.

    Parameters
    ----------
    n_states, n_actions:
        Sizes of the discrete state and action spaces.

    Notes
    -----
    ``version`` increases by one with every experience; planners use it to notice
    that the model changed. Planners read the model only through :meth:`view`; its
    arrays are private and reallocated when the model grows.
    """

    def __init__(self, n_states: int, n_actions: int) -> None:
        self.n_states = check_positive_int("n_states", n_states)
        self.n_actions = check_positive_int("n_actions", n_actions)
        n_sa = self.n_states * self.n_actions
        if n_sa >= 2**31 or self.n_states >= 2**31:
            raise ValueError(f"n_states * n_actions must be < 2**31, got {n_sa}")
        self._edges: Int32Array = np.zeros((_INITIAL_CAPACITY, k.N_COLUMNS), dtype=np.int32)
        self._edge_reward_sum: FloatArray = np.zeros(_INITIAL_CAPACITY, dtype=np.float64)
        self._succ_head: Int32Array = np.full(n_sa, -1, dtype=np.int32)
        self._pred_head: Int32Array = np.full(self.n_states, -1, dtype=np.int32)
        self._sa_count: IntArray = np.zeros(n_sa, dtype=np.int64)
        self._sa_reward_sum: FloatArray = np.zeros(n_sa, dtype=np.float64)
        # state-action indices in the order they were first observed
        self._observed: Int32Array = np.zeros(n_sa, dtype=np.int32)
        self._pred_ptr: IntArray = np.zeros(self.n_states + 1, dtype=np.int64)
        self._pred_sa: Int32Array = np.zeros(_INITIAL_CAPACITY, dtype=np.int32)
        self._pred_prob: FloatArray = np.zeros(_INITIAL_CAPACITY, dtype=np.float64)
        self._edge_slot: Int32Array = np.full(_INITIAL_CAPACITY, -1, dtype=np.int32)
        #: [n_edges, n_observed, n_snapshot, n_recent] (see qorl.model._kernels)
        self._sizes: IntArray = np.zeros(4, dtype=np.int64)
        self._version = 0
        self._views = self._read_only_views()
        self._view: ModelView | None = None  # the last view handed out

    @property
    def version(self) -> int:
        """Number of experiences added so far (changes whenever the model does)."""
        return self._version

    def _read_only_views(self) -> tuple[np.ndarray, ...]:
        """Read-only views of the arrays of :class:`ModelView`, in its field order.

        Rebuilt whenever an array is reallocated (:meth:`_reserve`), so that
        :meth:`view` costs at most one tuple and no array views.
        """
        return tuple(
            read_only(a)
            for a in (
                self._observed,
                self._edges,
                self._sa_count,
                self._sa_reward_sum,
                self._succ_head,
                self._pred_head,
                self._pred_ptr,
                self._pred_sa,
                self._pred_prob,
            )
        )

    def view(self) -> ModelView:
        """The model as planners read it: read-only arrays, valid until the next update.

        The same object is handed out until the model changes (a real-time planner
        calls ``plan`` many times between two experiences).
        """
        view = self._view
        if view is None or view.version != self._version:
            view = ModelView(self._version, int(self._sizes[1]), *self._views)
            self._view = view
        return view

    # ------------------------------------------------------------------ sizes
    @property
    def n_transitions(self) -> int:
        """Number of distinct observed (s, a, s', terminal) records."""
        return int(self._sizes[0])

    @property
    def n_observed(self) -> int:
        """Number of state-action pairs observed at least once."""
        return int(self._sizes[1])

    @property
    def n_experiences(self) -> int:
        """Total number of experiences added (the sum of all n(s, a))."""
        return int(self._sa_count.sum())

    @property
    def nbytes(self) -> int:
        """Bytes held by the model's arrays (including unused edge capacity)."""
        return int(sum(a.nbytes for a in self._arrays()))

    def _arrays(self) -> _KernelArrays:
        """The model's arrays, in the order :func:`~qorl.model._kernels.add_experiences`
        takes them."""
        return (
            self._edges,
            self._edge_reward_sum,
            self._succ_head,
            self._pred_head,
            self._sa_count,
            self._sa_reward_sum,
            self._observed,
            self._pred_ptr,
            self._pred_sa,
            self._pred_prob,
            self._edge_slot,
            self._sizes,
        )

    # ---------------------------------------------------------------- updates
    def _reserve(self, extra: int) -> None:
        need = int(self._sizes[0]) + extra
        cap = self._edges.shape[0]
        if need <= cap:
            return
        new_cap = max(need, 2 * cap)
        edges = np.zeros((new_cap, k.N_COLUMNS), dtype=np.int32)
        edges[:cap] = self._edges
        rsum = np.zeros(new_cap, dtype=np.float64)
        rsum[:cap] = self._edge_reward_sum
        pred_sa = np.zeros(new_cap, dtype=np.int32)
        pred_sa[:cap] = self._pred_sa
        pred_prob = np.zeros(new_cap, dtype=np.float64)
        pred_prob[:cap] = self._pred_prob
        slot = np.full(new_cap, -1, dtype=np.int32)
        slot[:cap] = self._edge_slot
        self._edges, self._edge_reward_sum = edges, rsum
        self._pred_sa, self._pred_prob, self._edge_slot = pred_sa, pred_prob, slot
        self._views = self._read_only_views()
        self._view = None

    def reserve(self, n_transitions: int) -> None:
        """Make room for ``n_transitions`` records in total (optional; avoids regrowth)."""
        n = check_nonnegative_int("n_transitions", n_transitions)
        self._reserve(max(0, n - self.n_transitions))

    def update(self, s: int, a: int, r: float, s_next: int, terminal: bool) -> None:
        """Add one experience ``(s, a, r, s', terminal)``.

        Raises ValueError (and changes nothing) for a state or action out of range, a
        reward that is NaN, infinite or beyond
        :data:`~qorl._validation.MAX_ABS_REWARD`, or a ``terminal`` that is not a bool.
        """
        s, a, r, s_next, terminal = check_experience(
            self.n_states, self.n_actions, s, a, r, s_next, terminal, "terminal"
        )
        self.update_unchecked(s, a, r, s_next, terminal)

    def update_unchecked(self, s: int, a: int, r: float, s_next: int, terminal: bool) -> None:
        """:meth:`update` without the checks, for callers that validated the experience.

        The agents validate each experience once, where it enters (their ``observe``),
        and then add the (possibly transformed) one here. Out-of-range values corrupt
        the model: use :meth:`update` for anything not validated.
        """
        self._add(
            np.array([s], dtype=np.int64),
            np.array([a], dtype=np.int64),
            np.array([r], dtype=np.float64),
            np.array([s_next], dtype=np.int64),
            np.array([terminal]),
        )
        self._version += 1

    def _add(
        self,
        states: IntArray,
        actions: IntArray,
        rewards: FloatArray,
        nexts: IntArray,
        terminals: BoolArray,
    ) -> None:
        """Hand validated experiences to the kernel, growing the edge arrays when it asks."""
        i = 0
        while True:
            i = k.add_experiences(
                *self._arrays(), states, actions, rewards, nexts, terminals, self.n_actions, i
            )
            if i >= states.shape[0]:
                return
            self._reserve(1)  # full: double the capacity and continue where it stopped

    def update_batch(self, s: Any, a: Any, r: Any, s_next: Any, terminal: Any) -> None:
        """Add many experiences at once (1-D arrays of equal length), in order.

        All inputs are checked before anything is added; on a bad value a ValueError
        names the array and the first offending entry.
        """
        names = ("state", "action", "reward", "next_state", "terminal")
        arrays = [np.asarray(x) for x in (s, a, r, s_next, terminal)]
        for name, arr in zip(names, arrays, strict=True):
            if arr.ndim != 1:
                raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
        n = arrays[0].shape[0]
        for name, arr in zip(names, arrays, strict=True):
            if arr.shape[0] != n:
                raise ValueError(
                    f"{name} has length {arr.shape[0]}, expected {n} (length of state)"
                )
        states = check_index_array("state", arrays[0], self.n_states)
        actions = check_index_array("action", arrays[1], self.n_actions)
        nexts = check_index_array("next_state", arrays[3], self.n_states)
        rewards = check_bounded_array("reward", arrays[2])
        terminals = check_bool_array("terminal", arrays[4])
        if n == 0:
            return
        self._add(states, actions, rewards, nexts, terminals)
        self._version += n

    # ------------------------------------------------------------- inspection
    def visits(self, s: int, a: int) -> int:
        """n(s, a): how often action ``a`` was observed in state ``s``."""
        s = check_index("state", s, self.n_states)
        a = check_index("action", a, self.n_actions)
        return int(self._sa_count[s * self.n_actions + a])

    def transitions(self, s: int, a: int) -> tuple[IntArray, FloatArray, FloatArray, BoolArray]:
        """The learned model of (s, a): ``(next_states, probabilities, mean_rewards, terminal)``.

        One entry per observed record, sorted by (next_state, terminal); empty arrays
        if (s, a) was never observed.
        """
        s = check_index("state", s, self.n_states)
        a = check_index("action", a, self.n_actions)
        sa = s * self.n_actions + a
        rows: list[tuple[int, int, int, float]] = []
        e = int(self._succ_head[sa])
        while e >= 0:
            row = self._edges[e]
            rows.append(
                (
                    int(row[k.NEXT]),
                    int(row[k.TERM]),
                    int(row[k.COUNT]),
                    float(self._edge_reward_sum[e]),
                )
            )
            e = int(row[k.SUCC])
        rows.sort()
        n = int(self._sa_count[sa])
        nexts = np.array([r[0] for r in rows], dtype=np.int64)
        terms = np.array([bool(r[1]) for r in rows], dtype=np.bool_)
        counts = np.array([r[2] for r in rows], dtype=np.float64)
        rsums = np.array([r[3] for r in rows], dtype=np.float64)
        probs = counts / n if n else counts
        means = rsums / counts if rows else rsums
        return nexts, probs, means, terms

    def predecessors(self, s_next: int) -> tuple[IntArray, IntArray, FloatArray]:
        """Pairs whose value depends on V(s'): ``(states, actions, p(s'|s,a))``.

        Only non-terminal records count (a terminal record carries no future value).
        Sorted by (state, action).
        """
        s_next = check_index("next_state", s_next, self.n_states)
        rows: list[tuple[int, float]] = []
        lo, hi = int(self._pred_ptr[s_next]), int(self._pred_ptr[s_next + 1])
        rows.extend(
            (int(sa), float(p))
            for sa, p in zip(self._pred_sa[lo:hi], self._pred_prob[lo:hi], strict=True)
        )
        e = int(self._pred_head[s_next])
        while e >= 0:
            row = self._edges[e]
            sa = int(row[k.SA])
            rows.append((sa, float(row[k.COUNT]) / float(self._sa_count[sa])))
            e = int(row[k.PRED])
        rows.sort()
        sas = np.array([r[0] for r in rows], dtype=np.int64)
        return (
            sas // self.n_actions,
            sas % self.n_actions,
            np.array([r[1] for r in rows], dtype=np.float64),
        )

    # ------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, np.ndarray]:
        """All arrays needed to rebuild this model exactly (edge arrays trimmed)."""
        n_e = self.n_transitions
        return {
            "edges": self._edges[:n_e].copy(),
            "edge_reward_sum": self._edge_reward_sum[:n_e].copy(),
            "succ_head": self._succ_head.copy(),
            "pred_head": self._pred_head.copy(),
            "sa_count": self._sa_count.copy(),
            "sa_reward_sum": self._sa_reward_sum.copy(),
            "observed": self._observed[: self.n_observed].copy(),
            "pred_ptr": self._pred_ptr.copy(),
            "pred_sa": self._pred_sa[: int(self._sizes[2])].copy(),
            "pred_prob": self._pred_prob[: int(self._sizes[2])].copy(),
            "edge_slot": self._edge_slot[:n_e].copy(),
            "sizes": self._sizes.copy(),
            "version": np.array([self._version], dtype=np.int64),
        }

    @classmethod
    def from_state_dict(
        cls, n_states: int, n_actions: int, state: dict[str, np.ndarray]
    ) -> TabularModel:
        """Rebuild a model saved by :meth:`state_dict`; ValueError if inconsistent."""
        model = cls(n_states, n_actions)
        n_sa = model.n_states * model.n_actions
        missing = sorted(set(_STATE_KEYS) - set(state))
        if missing:
            raise ValueError(f"model state is missing {', '.join(map(repr, missing))}")
        try:
            edges = np.asarray(state["edges"])
            rsum = np.asarray(state["edge_reward_sum"])
            n_e = edges.shape[0]
            ok = (
                edges.dtype == np.int32
                and edges.ndim == 2
                and edges.shape[1] == k.N_COLUMNS
                and rsum.shape == (n_e,)
                and state["succ_head"].shape == (n_sa,)
                and state["pred_head"].shape == (model.n_states,)
                and state["sa_count"].shape == (n_sa,)
                and state["sa_reward_sum"].shape == (n_sa,)
                and state["observed"].ndim == 1
                and state["version"].shape == (1,)
            )
            if ok and n_e:
                ok = bool(
                    (edges[:, k.NEXT] >= 0).all()
                    and (edges[:, k.NEXT] < model.n_states).all()
                    and (edges[:, k.SA] >= 0).all()
                    and (edges[:, k.SA] < n_sa).all()
                    and (edges[:, [k.SUCC, k.PRED]] >= -1).all()
                    and (edges[:, [k.SUCC, k.PRED]] < n_e).all()
                    and (edges[:, k.COUNT] >= 1).all()
                )
            ok = ok and bool((state["succ_head"] >= -1).all() and (state["succ_head"] < n_e).all())
            ok = ok and bool((state["pred_head"] >= -1).all() and (state["pred_head"] < n_e).all())
            ok = ok and int(state["observed"].shape[0]) == int((state["sa_count"] > 0).sum())
            sizes = np.asarray(state["sizes"])
            n_snap = int(sizes[2]) if sizes.shape == (4,) else -1
            ok = (
                ok
                and sizes.shape == (4,)
                and int(sizes[0]) == n_e
                and int(sizes[1]) == state["observed"].shape[0]
            )
            ok = ok and 0 <= n_snap <= n_e and state["pred_ptr"].shape == (model.n_states + 1,)
            ok = (
                ok and state["pred_sa"].shape == (n_snap,) and state["pred_prob"].shape == (n_snap,)
            )
            ok = ok and state["edge_slot"].shape == (n_e,)
            if ok:
                ptr = state["pred_ptr"]
                ok = bool(
                    ptr[0] == 0
                    and ptr[-1] == n_snap
                    and (np.diff(ptr) >= 0).all()
                    and ((state["edge_slot"] >= -1) & (state["edge_slot"] < n_snap)).all()
                    and ((state["pred_sa"] >= 0) & (state["pred_sa"] < n_sa)).all()
                )
            if ok:  # counts, rewards and the bookkeeping the kernels trust
                observed = np.asarray(state["observed"])
                ok = bool(
                    (state["sa_count"] >= 0).all()
                    and np.isfinite(rsum).all()
                    and np.isfinite(state["sa_reward_sum"]).all()
                    and np.isfinite(state["pred_prob"]).all()
                    and np.array_equal(np.sort(observed), np.flatnonzero(state["sa_count"] > 0))
                    and 0 <= int(sizes[3]) <= n_e
                    and int(state["version"][0]) >= 0
                )
            if ok:
                code = k.check_structure(
                    np.ascontiguousarray(edges, dtype=np.int32),
                    np.ascontiguousarray(state["succ_head"], dtype=np.int32),
                    np.ascontiguousarray(state["pred_head"], dtype=np.int32),
                    np.ascontiguousarray(state["sa_count"], dtype=np.int64),
                    np.ascontiguousarray(state["pred_ptr"], dtype=np.int64),
                    np.ascontiguousarray(state["pred_sa"], dtype=np.int32),
                    np.ascontiguousarray(state["pred_prob"], dtype=np.float64),
                    np.ascontiguousarray(state["edge_slot"], dtype=np.int32),
                    np.ascontiguousarray(sizes, dtype=np.int64),
                )
                if code:
                    raise ValueError(
                        f"model state is inconsistent (record lists or predecessor "
                        f"index, check {code} of qorl.model._kernels.check_structure)"
                    )
        except (KeyError, AttributeError, IndexError, TypeError) as exc:
            raise ValueError(f"model state is incomplete or malformed: {exc!r}") from exc
        if not ok:
            raise ValueError(
                "model state is inconsistent (shapes, dtypes, counts or indices out of range)"
            )
        model._reserve(n_e)
        model._edges[:n_e] = edges
        model._edge_reward_sum[:n_e] = rsum
        model._succ_head[:] = state["succ_head"]
        model._pred_head[:] = state["pred_head"]
        model._sa_count[:] = state["sa_count"]
        model._sa_reward_sum[:] = state["sa_reward_sum"]
        n_obs = int(state["observed"].shape[0])
        model._observed[:n_obs] = state["observed"]
        model._pred_ptr[:] = state["pred_ptr"]
        model._pred_sa[:n_snap] = state["pred_sa"]
        model._pred_prob[:n_snap] = state["pred_prob"]
        model._edge_slot[:n_e] = state["edge_slot"]
        model._sizes[:] = state["sizes"]
        model._version = int(state["version"][0])
        model._view = None
        return model

    def __repr__(self) -> str:
        return (
            f"TabularModel(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"n_observed={self.n_observed}, n_transitions={self.n_transitions})"
        )
