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

import math
from typing import Any

import numpy as np

from qorl._types import BoolArray, FloatArray, Int32Array, IntArray
from qorl.model import _kernels as k

#: Initial number of edge rows (grown by doubling).
_INITIAL_CAPACITY = 64


def _check_size(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _show(value: object) -> str:
    """repr of a value, with numpy scalars shown as plain Python numbers."""
    return repr(value.item()) if isinstance(value, np.generic) else repr(value)


def check_index(name: str, value: object, size: int) -> int:
    """Return ``value`` as an int if it is an integer in ``[0, size)``, else raise ValueError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer in [0, {size}), got {_show(value)}")
    if not 0 <= value < size:
        raise ValueError(f"{name} must be an integer in [0, {size}), got {_show(value)}")
    return int(value)


def check_reward(value: object) -> float:
    """Return ``value`` as a float if it is a finite real number, else raise ValueError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (int, float, np.integer, np.floating)
    ):
        raise ValueError(f"reward must be a finite real number, got {_show(value)}")
    r = float(value)
    if not math.isfinite(r):
        raise ValueError(f"reward must be a finite real number, got {_show(value)}")
    return r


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
    that the model changed. The arrays named ``edges`` etc. are exposed for the
    planners' kernels; they are reallocated when the model grows, so never keep a
    reference across updates.
    """

    def __init__(self, n_states: int, n_actions: int) -> None:
        self.n_states = _check_size("n_states", n_states)
        self.n_actions = _check_size("n_actions", n_actions)
        n_sa = self.n_states * self.n_actions
        if n_sa >= 2**31 or self.n_states >= 2**31:
            raise ValueError(f"n_states * n_actions must be < 2**31, got {n_sa}")
        self.edges: Int32Array = np.zeros((_INITIAL_CAPACITY, k.N_COLUMNS), dtype=np.int32)
        self.edge_reward_sum: FloatArray = np.zeros(_INITIAL_CAPACITY, dtype=np.float64)
        self.succ_head: Int32Array = np.full(n_sa, -1, dtype=np.int32)
        self.pred_head: Int32Array = np.full(self.n_states, -1, dtype=np.int32)
        self.sa_count: IntArray = np.zeros(n_sa, dtype=np.int64)
        self.sa_reward_sum: FloatArray = np.zeros(n_sa, dtype=np.float64)
        #: State-action indices in the order they were first observed.
        self.observed: Int32Array = np.zeros(n_sa, dtype=np.int32)
        self.pred_ptr: IntArray = np.zeros(self.n_states + 1, dtype=np.int64)
        self.pred_sa: Int32Array = np.zeros(_INITIAL_CAPACITY, dtype=np.int32)
        self.pred_prob: FloatArray = np.zeros(_INITIAL_CAPACITY, dtype=np.float64)
        self.edge_slot: Int32Array = np.full(_INITIAL_CAPACITY, -1, dtype=np.int32)
        #: [n_edges, n_observed, n_snapshot, n_recent] (see qorl.model._kernels)
        self._sizes: IntArray = np.zeros(4, dtype=np.int64)
        self.version = 0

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
        return int(self.sa_count.sum())

    @property
    def nbytes(self) -> int:
        """Bytes held by the model's arrays (including unused edge capacity)."""
        return int(sum(a.nbytes for a in self._arrays()))

    def _arrays(self) -> tuple[np.ndarray, ...]:
        return (
            self.edges,
            self.edge_reward_sum,
            self.succ_head,
            self.pred_head,
            self.sa_count,
            self.sa_reward_sum,
            self.observed,
            self.pred_ptr,
            self.pred_sa,
            self.pred_prob,
            self.edge_slot,
            self._sizes,
        )

    # ---------------------------------------------------------------- updates
    def _reserve(self, extra: int) -> None:
        need = int(self._sizes[0]) + extra
        cap = self.edges.shape[0]
        if need <= cap:
            return
        new_cap = max(need, 2 * cap)
        edges = np.zeros((new_cap, k.N_COLUMNS), dtype=np.int32)
        edges[:cap] = self.edges
        rsum = np.zeros(new_cap, dtype=np.float64)
        rsum[:cap] = self.edge_reward_sum
        pred_sa = np.zeros(new_cap, dtype=np.int32)
        pred_sa[:cap] = self.pred_sa
        pred_prob = np.zeros(new_cap, dtype=np.float64)
        pred_prob[:cap] = self.pred_prob
        slot = np.full(new_cap, -1, dtype=np.int32)
        slot[:cap] = self.edge_slot
        self.edges, self.edge_reward_sum = edges, rsum
        self.pred_sa, self.pred_prob, self.edge_slot = pred_sa, pred_prob, slot

    def reserve(self, n_transitions: int) -> None:
        """Make room for ``n_transitions`` records in total (optional; avoids regrowth)."""
        if (
            isinstance(n_transitions, bool)
            or not isinstance(n_transitions, (int, np.integer))
            or n_transitions < 0
        ):
            raise ValueError(f"n_transitions must be a non-negative integer, got {n_transitions!r}")
        self._reserve(max(0, int(n_transitions) - self.n_transitions))

    def update(self, s: int, a: int, r: float, s_next: int, terminal: bool) -> None:
        """Add one experience ``(s, a, r, s', terminal)``.

        Raises ValueError (and changes nothing) for a state or action out of range or
        a NaN / infinite reward.
        """
        s = check_index("state", s, self.n_states)
        a = check_index("action", a, self.n_actions)
        s_next = check_index("next_state", s_next, self.n_states)
        r = check_reward(r)
        if not isinstance(terminal, (bool, np.bool_)):
            raise ValueError(f"terminal must be a bool, got {terminal!r}")
        self._add(
            np.array([s], dtype=np.int64),
            np.array([a], dtype=np.int64),
            np.array([r], dtype=np.float64),
            np.array([s_next], dtype=np.int64),
            np.array([bool(terminal)]),
        )
        self.version += 1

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
                self.edges,
                self.edge_reward_sum,
                self.succ_head,
                self.pred_head,
                self.sa_count,
                self.sa_reward_sum,
                self.observed,
                self.pred_ptr,
                self.pred_sa,
                self.pred_prob,
                self.edge_slot,
                self._sizes,
                states,
                actions,
                rewards,
                nexts,
                terminals,
                self.n_actions,
                i,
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
        states = self._check_int_array("state", arrays[0], self.n_states)
        actions = self._check_int_array("action", arrays[1], self.n_actions)
        nexts = self._check_int_array("next_state", arrays[3], self.n_states)
        if n and arrays[2].dtype.kind not in "iuf":
            raise ValueError(
                f"reward must be an array of real numbers, got dtype {arrays[2].dtype}"
            )
        rewards = arrays[2].astype(np.float64)
        bad = ~np.isfinite(rewards)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"reward must be finite, got reward[{i}] = {rewards[i].item()!r}")
        if n and arrays[4].dtype != np.bool_:
            raise ValueError(f"terminal must be a bool array, got dtype {arrays[4].dtype}")
        if n == 0:
            return
        self._add(states, actions, rewards, nexts, arrays[4].astype(np.bool_))
        self.version += n

    @staticmethod
    def _check_int_array(name: str, arr: np.ndarray, size: int) -> IntArray:
        if arr.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        if arr.dtype.kind not in "iu":
            raise ValueError(f"{name} must be an integer array, got dtype {arr.dtype}")
        bad = (arr < 0) | (arr >= size)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name} must be in [0, {size}), got {name}[{i}] = {arr[i].item()!r}")
        return arr.astype(np.int64)

    # ------------------------------------------------------------- inspection
    def visits(self, s: int, a: int) -> int:
        """n(s, a): how often action ``a`` was observed in state ``s``."""
        s = check_index("state", s, self.n_states)
        a = check_index("action", a, self.n_actions)
        return int(self.sa_count[s * self.n_actions + a])

    def transitions(self, s: int, a: int) -> tuple[IntArray, FloatArray, FloatArray, BoolArray]:
        """The learned model of (s, a): ``(next_states, probabilities, mean_rewards, terminal)``.

        One entry per observed record, sorted by (next_state, terminal); empty arrays
        if (s, a) was never observed.
        """
        s = check_index("state", s, self.n_states)
        a = check_index("action", a, self.n_actions)
        sa = s * self.n_actions + a
        rows: list[tuple[int, int, int, float]] = []
        e = int(self.succ_head[sa])
        while e >= 0:
            row = self.edges[e]
            rows.append(
                (
                    int(row[k.NEXT]),
                    int(row[k.TERM]),
                    int(row[k.COUNT]),
                    float(self.edge_reward_sum[e]),
                )
            )
            e = int(row[k.SUCC])
        rows.sort()
        n = int(self.sa_count[sa])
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
        lo, hi = int(self.pred_ptr[s_next]), int(self.pred_ptr[s_next + 1])
        rows.extend(
            (int(sa), float(p))
            for sa, p in zip(self.pred_sa[lo:hi], self.pred_prob[lo:hi], strict=True)
        )
        e = int(self.pred_head[s_next])
        while e >= 0:
            row = self.edges[e]
            sa = int(row[k.SA])
            rows.append((sa, float(row[k.COUNT]) / float(self.sa_count[sa])))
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
            "edges": self.edges[:n_e].copy(),
            "edge_reward_sum": self.edge_reward_sum[:n_e].copy(),
            "succ_head": self.succ_head.copy(),
            "pred_head": self.pred_head.copy(),
            "sa_count": self.sa_count.copy(),
            "sa_reward_sum": self.sa_reward_sum.copy(),
            "observed": self.observed[: self.n_observed].copy(),
            "pred_ptr": self.pred_ptr.copy(),
            "pred_sa": self.pred_sa[: int(self._sizes[2])].copy(),
            "pred_prob": self.pred_prob[: int(self._sizes[2])].copy(),
            "edge_slot": self.edge_slot[:n_e].copy(),
            "sizes": self._sizes.copy(),
            "version": np.array([self.version], dtype=np.int64),
        }

    @classmethod
    def from_state_dict(
        cls, n_states: int, n_actions: int, state: dict[str, np.ndarray]
    ) -> TabularModel:
        """Rebuild a model saved by :meth:`state_dict`; ValueError if inconsistent."""
        model = cls(n_states, n_actions)
        n_sa = model.n_states * model.n_actions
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
        model.edges[:n_e] = edges
        model.edge_reward_sum[:n_e] = rsum
        model.succ_head[:] = state["succ_head"]
        model.pred_head[:] = state["pred_head"]
        model.sa_count[:] = state["sa_count"]
        model.sa_reward_sum[:] = state["sa_reward_sum"]
        n_obs = int(state["observed"].shape[0])
        model.observed[:n_obs] = state["observed"]
        model.pred_ptr[:] = state["pred_ptr"]
        model.pred_sa[:n_snap] = state["pred_sa"]
        model.pred_prob[:n_snap] = state["pred_prob"]
        model.edge_slot[:n_e] = state["edge_slot"]
        model._sizes[:] = state["sizes"]
        model.version = int(state["version"][0])
        return model

    def __repr__(self) -> str:
        return (
            f"TabularModel(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"n_observed={self.n_observed}, n_transitions={self.n_transitions})"
        )
