"""numba kernels of :class:`qorl.model.tabular.TabularModel` (no input checking here).

Edge layout: ``edges`` is an ``(capacity, 6)`` int32 array, one row per distinct
observed transition record ``(s, a, s', terminal)``; the columns are named by the
constants below. ``edge_reward_sum`` holds the sum of the rewards seen on each record.

Predecessor index: a compressed snapshot (CSR) of the non-terminal records sorted
by next state, ``pred_ptr[s'] .. pred_ptr[s'+1]`` indexing ``pred_sa`` (the pair)
and ``pred_prob`` (p(s'|s,a), kept current on every experience through
``edge_slot[e]``, the CSR slot of record e), plus a linked list from
``pred_head[s']`` through column ``PRED`` of the records added since the snapshot.
The snapshot is rebuilt (counting sort, O(n_records + n_states)) when the recent
records outnumber max(64, snapshot size / 8), so predecessor scans are mostly
sequential in memory: that is what makes Prioritized Sweeping fast on large models.
"""

from __future__ import annotations

import numba
import numpy as np

#: Column of ``edges``: the next state s'.
NEXT = 0
#: Column of ``edges``: the state-action index ``s * n_actions + a``.
SA = 1
#: Column of ``edges``: how often the record was observed.
COUNT = 2
#: Column of ``edges``: 1 if s' was terminal on this record, else 0.
TERM = 3
#: Column of ``edges``: next record in the successor list of the same (s, a), or -1.
SUCC = 4
#: Column of ``edges``: next non-terminal record in the predecessor list of s', or -1.
PRED = 5
#: Number of columns of ``edges``.
N_COLUMNS = 6

#: Entries of ``sizes``: records, observed pairs, records in the CSR snapshot,
#: records added since the snapshot.
N_EDGES, N_OBSERVED, N_SNAPSHOT, N_RECENT = 0, 1, 2, 3


@numba.njit(cache=True, error_model="numpy")
def rebuild_predecessors(
    edges: np.ndarray,
    sa_count: np.ndarray,
    pred_head: np.ndarray,
    pred_ptr: np.ndarray,
    pred_sa: np.ndarray,
    pred_prob: np.ndarray,
    edge_slot: np.ndarray,
    sizes: np.ndarray,
) -> None:
    """Rebuild the CSR predecessor snapshot from all non-terminal records."""
    n_edges = sizes[N_EDGES]
    n_states = pred_head.shape[0]
    for s in range(n_states + 1):
        pred_ptr[s] = 0
    for e in range(n_edges):
        if edges[e, TERM] == 0:
            pred_ptr[edges[e, NEXT] + 1] += 1
    for s in range(n_states):
        pred_ptr[s + 1] += pred_ptr[s]
    fill = pred_ptr[:n_states].copy()
    for e in range(n_edges):
        edges[e, PRED] = -1
        if edges[e, TERM] == 0:
            s2 = edges[e, NEXT]
            j = fill[s2]
            fill[s2] = j + 1
            sa = edges[e, SA]
            pred_sa[j] = sa
            pred_prob[j] = edges[e, COUNT] / sa_count[sa]
            edge_slot[e] = j
        else:
            edge_slot[e] = -1
    for s in range(n_states):
        pred_head[s] = -1
    sizes[N_SNAPSHOT] = pred_ptr[n_states]
    sizes[N_RECENT] = 0


@numba.njit(cache=True, error_model="numpy")
def add_experiences(
    edges: np.ndarray,
    edge_reward_sum: np.ndarray,
    succ_head: np.ndarray,
    pred_head: np.ndarray,
    sa_count: np.ndarray,
    sa_reward_sum: np.ndarray,
    observed: np.ndarray,
    pred_ptr: np.ndarray,
    pred_sa: np.ndarray,
    pred_prob: np.ndarray,
    edge_slot: np.ndarray,
    sizes: np.ndarray,
    states: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    next_states: np.ndarray,
    terminals: np.ndarray,
    n_actions: int,
    start: int,
) -> int:
    """Add experiences ``start, start + 1, ...`` to the counts, in order; ``sizes`` is updated.

    Stops before the first experience that needs a new edge row when the edge arrays
    are full, and returns its index (``len(states)`` when all were added): the caller
    grows the arrays and calls again from there, so capacity follows the number of
    distinct records, never the batch size.
    """
    for i in range(start, states.shape[0]):
        sa = states[i] * n_actions + actions[i]
        s2 = next_states[i]
        t = 1 if terminals[i] else 0
        e = succ_head[sa]
        while e >= 0:
            if edges[e, NEXT] == s2 and edges[e, TERM] == t:
                break
            e = edges[e, SUCC]
        if e < 0:
            if sizes[N_EDGES] >= edges.shape[0]:
                return i
            e = sizes[N_EDGES]
            sizes[N_EDGES] += 1
            edges[e, NEXT] = s2
            edges[e, SA] = sa
            edges[e, COUNT] = 0
            edges[e, TERM] = t
            edges[e, SUCC] = succ_head[sa]
            succ_head[sa] = e
            edge_slot[e] = -1
            if t == 0:
                edges[e, PRED] = pred_head[s2]
                pred_head[s2] = e
                sizes[N_RECENT] += 1
            else:
                edges[e, PRED] = -1
            edge_reward_sum[e] = 0.0
        if sa_count[sa] == 0:
            observed[sizes[N_OBSERVED]] = sa
            sizes[N_OBSERVED] += 1
        edges[e, COUNT] += 1
        edge_reward_sum[e] += rewards[i]
        sa_count[sa] += 1
        sa_reward_sum[sa] += rewards[i]
        # keep the snapshot's probabilities p(.|s,a) current
        n = sa_count[sa]
        f = succ_head[sa]
        while f >= 0:
            j = edge_slot[f]
            if j >= 0:
                pred_prob[j] = edges[f, COUNT] / n
            f = edges[f, SUCC]
        if sizes[N_RECENT] > 64 and sizes[N_RECENT] > sizes[N_SNAPSHOT] // 8:
            rebuild_predecessors(
                edges, sa_count, pred_head, pred_ptr, pred_sa, pred_prob, edge_slot, sizes
            )
    return states.shape[0]


@numba.njit(cache=True)
def check_structure(
    edges: np.ndarray,
    succ_head: np.ndarray,
    pred_head: np.ndarray,
    sa_count: np.ndarray,
    pred_ptr: np.ndarray,
    pred_sa: np.ndarray,
    pred_prob: np.ndarray,
    edge_slot: np.ndarray,
    sizes: np.ndarray,
) -> int:
    """0 if the linked lists and the predecessor index of a loaded model are consistent.

    Otherwise a positive code saying what is wrong. The caller has checked shapes and
    that every index lies in range; this walks every list (each record visited once,
    so a corrupt cycle cannot hang it) and checks what the other kernels rely on:
    each record lies in its own pair's successor list, the counts add up to n(s, a),
    each non-terminal record is either in the CSR snapshot (with its current
    probability) or in the recent list of its next state, and terminal records in
    neither.
    """
    n_edges = sizes[N_EDGES]
    n_snapshot = sizes[N_SNAPSHOT]
    seen = np.zeros(n_edges, dtype=np.uint8)  # 1: in a successor list, 2: also a recent predecessor
    for sa in range(succ_head.shape[0]):
        total = 0
        e = succ_head[sa]
        while e >= 0:
            if seen[e] != 0 or edges[e, SA] != sa:
                return 1  # a record in two lists, a cycle, or in a foreign pair's list
            seen[e] = 1
            total += edges[e, COUNT]
            e = edges[e, SUCC]
        if total != sa_count[sa]:
            return 2  # the record counts do not add up to n(s, a)
    for e in range(n_edges):
        if seen[e] == 0:
            return 3  # a record in no successor list
        if edges[e, TERM] != 0 and edges[e, TERM] != 1:
            return 4
    recent = 0
    for s in range(pred_head.shape[0]):
        e = pred_head[s]
        while e >= 0:
            if seen[e] != 1 or edges[e, NEXT] != s or edges[e, TERM] != 0 or edge_slot[e] >= 0:
                return 5  # a bad or repeated recent predecessor record
            seen[e] = 2
            recent += 1
            e = edges[e, PRED]
    if recent != sizes[N_RECENT]:
        return 6
    covered = np.zeros(n_snapshot, dtype=np.uint8)
    for e in range(n_edges):
        j = edge_slot[e]
        if edges[e, TERM] == 1 or seen[e] == 2:
            if j != -1:
                return 7  # a terminal or recent record with a snapshot slot
            continue
        s2 = edges[e, NEXT]
        sa = edges[e, SA]
        if j < pred_ptr[s2] or j >= pred_ptr[s2 + 1] or covered[j] != 0 or pred_sa[j] != sa:
            return 8  # a snapshot record in the wrong slot
        if pred_prob[j] != edges[e, COUNT] / sa_count[sa]:
            return 9  # a stale snapshot probability
        covered[j] = 1
    for j in range(n_snapshot):
        if covered[j] == 0:
            return 10  # a snapshot slot of no record
    return 0
