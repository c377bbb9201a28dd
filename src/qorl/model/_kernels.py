"""numba kernels of :class:`qorl.model.tabular.TabularModel` (no input checking here).

Edge layout: ``edges`` is an ``(capacity, 6)`` int32 array, one row per distinct
observed transition record ``(s, a, s', terminal)``; the columns are named by the
constants below. ``edge_reward_sum`` holds the sum of the rewards seen on each record.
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


@numba.njit(cache=True)
def add_experiences(
    edges: np.ndarray,
    edge_reward_sum: np.ndarray,
    succ_head: np.ndarray,
    pred_head: np.ndarray,
    sa_count: np.ndarray,
    sa_reward_sum: np.ndarray,
    observed: np.ndarray,
    sizes: np.ndarray,
    states: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    next_states: np.ndarray,
    terminals: np.ndarray,
    n_actions: int,
) -> None:
    """Add experiences to the counts. ``sizes = [n_edges, n_observed]`` is updated.

    The caller guarantees capacity for ``len(states)`` new edge rows.
    """
    for i in range(states.shape[0]):
        sa = states[i] * n_actions + actions[i]
        s2 = next_states[i]
        t = 1 if terminals[i] else 0
        e = succ_head[sa]
        while e >= 0:
            if edges[e, NEXT] == s2 and edges[e, TERM] == t:
                break
            e = edges[e, SUCC]
        if e < 0:
            e = sizes[0]
            sizes[0] += 1
            edges[e, NEXT] = s2
            edges[e, SA] = sa
            edges[e, COUNT] = 0
            edges[e, TERM] = t
            edges[e, SUCC] = succ_head[sa]
            succ_head[sa] = e
            if t == 0:
                edges[e, PRED] = pred_head[s2]
                pred_head[s2] = e
            else:
                edges[e, PRED] = -1
            edge_reward_sum[e] = 0.0
        if sa_count[sa] == 0:
            observed[sizes[1]] = sa
            sizes[1] += 1
        edges[e, COUNT] += 1
        edge_reward_sum[e] += rewards[i]
        sa_count[sa] += 1
        sa_reward_sum[sa] += rewards[i]
