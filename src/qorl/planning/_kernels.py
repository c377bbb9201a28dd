"""numba kernels of the planners: expected backups and an indexed max-priority queue.

No input checking here; :mod:`qorl.planning.prioritized_sweeping` and
:mod:`qorl.planning.value_iteration` validate everything first.

The expected backup of a pair (s, a) on the learned model (SPEC 2) is

    Q(s, a) = sum_e p_e [ r_e + gamma * V(s'_e) * (1 - terminal_e) ]
            = ( R(s, a) + gamma * sum_{e non-terminal} n_e V(s'_e) ) / n(s, a)

where e runs over the observed records of (s, a), n_e their counts, R(s, a) the sum
of all rewards seen after (s, a), and V(s) = max_a Q(s, a) is cached per state.
"""

from __future__ import annotations

import numba
import numpy as np

from qorl.model._kernels import COUNT, NEXT, PRED, SA, SUCC, TERM


@numba.njit(cache=True, inline="always", error_model="numpy")
def expected_backup(
    sa: int,
    v: np.ndarray,
    edges: np.ndarray,
    sa_count: np.ndarray,
    sa_reward_sum: np.ndarray,
    succ_head: np.ndarray,
    gamma: float,
) -> float:
    """One full expected backup of pair ``sa`` (which must have n(s, a) > 0)."""
    acc = 0.0
    e = succ_head[sa]
    while e >= 0:
        if edges[e, TERM] == 0:
            acc += edges[e, COUNT] * v[edges[e, NEXT]]
        e = edges[e, SUCC]
    return (sa_reward_sum[sa] + gamma * acc) / sa_count[sa]


@numba.njit(cache=True, error_model="numpy")
def row_max(q: np.ndarray, s: int) -> float:
    """max_a q[s, a]."""
    m = q[s, 0]
    for j in range(1, q.shape[1]):
        if q[s, j] > m:
            m = q[s, j]
    return m


@numba.njit(cache=True, inline="always", error_model="numpy")
def value_after_write(q: np.ndarray, s: int, q_new: float, q_old: float, v_old: float) -> float:
    """V(s) = max_a Q(s, a) after one entry of row s changed from ``q_old`` to ``q_new``.

    ``v_old`` is the cached V(s) before the write. The row is rescanned only when the
    entry that held the max went down.
    """
    if q_new >= v_old:
        return q_new
    if q_old < v_old:
        return v_old  # another action holds the max, unchanged
    return row_max(q, s)


@numba.njit(cache=True, inline="always", error_model="numpy")
def backup_in_place(
    sa: int,
    q: np.ndarray,
    v: np.ndarray,
    edges: np.ndarray,
    sa_count: np.ndarray,
    sa_reward_sum: np.ndarray,
    succ_head: np.ndarray,
    gamma: float,
) -> tuple[int, float, float]:
    """:func:`expected_backup` of pair ``sa`` written into ``q`` and the cached ``v``;
    returns (s, new Q, old Q)."""
    q_new = expected_backup(sa, v, edges, sa_count, sa_reward_sum, succ_head, gamma)
    n_actions = q.shape[1]
    s = sa // n_actions
    a = sa - s * n_actions
    q_old = q[s, a]
    q[s, a] = q_new
    v[s] = value_after_write(q, s, q_new, q_old, v[s])
    return s, q_new, q_old


# ---------------------------------------------------------------- priority queue
# An indexed 4-ary max-heap: heap_sa[i] is the pair at position i, heap_key[i] its
# priority, pos[sa] its position or -1, sa_key[sa] its priority or 0 if not queued.
# Priorities are > 0, so one random read of sa_key decides most promotions. The
# children of i are 4i+1 .. 4i+4: shallower than a binary heap, about 20% faster pops
# on the robot-sized model.
@numba.njit(cache=True, inline="always", error_model="numpy")
def place(
    heap_sa: np.ndarray, heap_key: np.ndarray, pos: np.ndarray, i: int, sa: int, key: float
) -> None:
    """Put ``sa`` with ``key`` at position ``i``."""
    heap_sa[i] = sa
    heap_key[i] = key
    pos[sa] = i


@numba.njit(cache=True, inline="always", error_model="numpy")
def sift_up(
    heap_sa: np.ndarray,
    heap_key: np.ndarray,
    pos: np.ndarray,
    i: int,
    sa: int,
    key: float,
    above_equal: bool,
) -> None:
    """Place ``sa`` with ``key`` at hole ``i`` and move it up (past equal keys if asked)."""
    while i > 0:
        parent = (i - 1) >> 2
        pk = heap_key[parent]
        if pk > key or (pk == key and not above_equal):
            break
        place(heap_sa, heap_key, pos, i, heap_sa[parent], pk)
        i = parent
    place(heap_sa, heap_key, pos, i, sa, key)


@numba.njit(cache=True, inline="always", error_model="numpy")
def sift_down(
    heap_sa: np.ndarray,
    heap_key: np.ndarray,
    pos: np.ndarray,
    i: int,
    sa: int,
    key: float,
    size: int,
) -> None:
    """Place ``sa`` with ``key`` at hole ``i`` and move it down in a heap of ``size``."""
    while True:
        first = 4 * i + 1
        if first >= size:
            break
        child = first
        ck = heap_key[first]
        last = min(first + 4, size)
        for c in range(first + 1, last):
            kc = heap_key[c]
            if kc > ck:
                child = c
                ck = kc
        if ck <= key:
            break
        place(heap_sa, heap_key, pos, i, heap_sa[child], ck)
        i = child
    place(heap_sa, heap_key, pos, i, sa, key)


@numba.njit(cache=True, error_model="numpy")
def promote(
    heap_sa: np.ndarray,
    heap_key: np.ndarray,
    pos: np.ndarray,
    sa_key: np.ndarray,
    size_arr: np.ndarray,
    sa: int,
    key: float,
    above_equal: bool,
) -> None:
    """Insert ``sa`` with priority ``key`` > 0, or raise its priority to ``key`` if higher.

    ``sa_key[sa]`` is the priority of a queued pair and 0 for one not queued.
    """
    cur = sa_key[sa]
    if cur == 0.0:
        i = size_arr[0]
        size_arr[0] = i + 1
    elif key > cur or (above_equal and key == cur):
        i = pos[sa]
    else:
        return
    sa_key[sa] = key
    sift_up(heap_sa, heap_key, pos, i, sa, key, above_equal)


# ---------------------------------------------------------- prioritized sweeping
@numba.njit(cache=True, error_model="numpy")
def prioritized_sweeping(
    q: np.ndarray,
    v: np.ndarray,
    v_ref: np.ndarray,
    heap_sa: np.ndarray,
    heap_key: np.ndarray,
    pos: np.ndarray,
    sa_key: np.ndarray,
    size_arr: np.ndarray,
    edges: np.ndarray,
    sa_count: np.ndarray,
    sa_reward_sum: np.ndarray,
    succ_head: np.ndarray,
    pred_head: np.ndarray,
    pred_ptr: np.ndarray,
    pred_sa: np.ndarray,
    pred_prob: np.ndarray,
    gamma: float,
    theta: float,
    max_updates: int,
    bonus: np.ndarray,
    min_count: int,
) -> int:
    """Run the inner loop of Algorithm 1 for at most ``max_updates`` backups.

    Returns the number of backups done (fewer if the queue ran empty). Popped pairs
    seen fewer than ``min_count`` times (1: never observed, n = 0) are dropped without
    a backup and not counted: they keep their (optimistic) Q. ``bonus[sa]`` is added to
    every backup of pair sa (optimism planned through the model; all 0 for the paper).
    See :class:`qorl.planning.prioritized_sweeping.PrioritizedSweeping` for the
    propagation rule.
    """
    n_actions = q.shape[1]
    size = size_arr[0]
    done = 0
    while done < max_updates and size > 0:
        # pop the top pair
        sa = heap_sa[0]
        pos[sa] = -1
        sa_key[sa] = 0.0
        size -= 1
        if size > 0:
            sift_down(heap_sa, heap_key, pos, 0, heap_sa[size], heap_key[size], size)
        n = sa_count[sa]
        if n < min_count:
            continue
        done += 1
        # backup_in_place written out: called here it measured ~3% fewer agent steps/s
        sp = sa // n_actions
        ap = sa - sp * n_actions
        qp = expected_backup(sa, v, edges, sa_count, sa_reward_sum, succ_head, gamma) + bonus[sa]
        q_old = q[sp, ap]
        q[sp, ap] = qp
        delta = abs(qp - q_old)
        v_new = value_after_write(q, sp, qp, q_old, v[sp])
        v[sp] = v_new
        if qp == v_new and delta > theta:
            change = delta  # the paper's max-condition
        else:
            change = abs(v_new - v_ref[sp])  # the fix: V(sp) drifted (see class docs)
            if not change > theta:
                continue
        v_ref[sp] = v_new
        # every predecessor: the snapshot's slots, then the records added since. One
        # loop with one promotion step (an inlined helper called from two loops ran at
        # half the speed in bench/planning.py)
        j, j_end, e = pred_ptr[sp], pred_ptr[sp + 1], pred_head[sp]
        while True:
            if j < j_end:
                psa = pred_sa[j]
                prio = pred_prob[j] * change
                j += 1
            elif e >= 0:
                psa = edges[e, SA]
                prio = edges[e, COUNT] / sa_count[psa] * change
                e = edges[e, PRED]
            else:
                break
            cur = sa_key[psa]
            if prio > cur:  # also means prio > 0: queue it, or increase its key
                sa_key[psa] = prio
                if cur == 0.0:
                    i = size
                    size += 1
                else:
                    i = pos[psa]
                sift_up(heap_sa, heap_key, pos, i, psa, prio, False)
    size_arr[0] = size
    return done


# ---------------------------------------------------------------- value iteration
@numba.njit(cache=True, error_model="numpy")
def value_iteration_chunk(
    q: np.ndarray,
    v: np.ndarray,
    observed: np.ndarray,
    start: int,
    count: int,
    edges: np.ndarray,
    sa_count: np.ndarray,
    sa_reward_sum: np.ndarray,
    succ_head: np.ndarray,
    gamma: float,
) -> float:
    """Back up ``observed[start:start+count]`` in order (Gauss-Seidel); return max |change|."""
    max_change = 0.0
    for i in range(start, start + count):
        _, q_new, q_old = backup_in_place(
            observed[i], q, v, edges, sa_count, sa_reward_sum, succ_head, gamma
        )
        d = abs(q_new - q_old)
        if d > max_change:
            max_change = d
    return max_change
