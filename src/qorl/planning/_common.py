"""Validation helpers shared by the planners."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

#: Backups per kernel call when a deadline is given: the clock is read between
#: chunks (numba cannot read it), so this bounds the overshoot past the deadline
#: (about 256 backups, well under 0.1 ms on the 189 x 6 robot model).
DEADLINE_CHUNK = 256

#: Stand-in for "no limit" on the number of backups.
UNLIMITED = 2**62


def check_gamma(gamma: object) -> float:
    """Return gamma as a float if it lies in [0, 1], else raise ValueError."""
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.integer, np.floating)):
        raise ValueError(f"gamma must be a number in [0, 1], got {gamma!r}")
    g = float(gamma)
    if not 0.0 <= g <= 1.0:
        raise ValueError(f"gamma must be a number in [0, 1], got {gamma!r}")
    return g


def check_theta(theta: object) -> float:
    """Return theta as a float if it is finite and >= 0, else raise ValueError."""
    if isinstance(theta, bool) or not isinstance(theta, (int, float, np.integer, np.floating)):
        raise ValueError(f"theta must be a finite number >= 0, got {theta!r}")
    t = float(theta)
    if not (math.isfinite(t) and t >= 0.0):
        raise ValueError(f"theta must be a finite number >= 0, got {theta!r}")
    return t


def check_budget(max_updates: object, deadline: object) -> tuple[int, float | None]:
    """Validate ``plan`` arguments; return (budget, deadline)."""
    if max_updates is None:
        budget = UNLIMITED
    elif (
        isinstance(max_updates, bool)
        or not isinstance(max_updates, (int, np.integer))
        or max_updates < 0
    ):
        raise ValueError(f"max_updates must be None or an integer >= 0, got {max_updates!r}")
    else:
        budget = int(max_updates)
    if deadline is None:
        return budget, None
    if isinstance(deadline, bool) or not isinstance(
        deadline, (int, float, np.integer, np.floating)
    ):
        raise ValueError(f"deadline must be None or a time.perf_counter() value, got {deadline!r}")
    d = float(deadline)
    if math.isnan(d):
        raise ValueError(f"deadline must be None or a time.perf_counter() value, got {deadline!r}")
    return budget, d


def initial_q(q_init: object, n_states: int, n_actions: int) -> npt.NDArray[np.float64]:
    """The initial Q table: a finite scalar, a per-state ``(n_states,)`` array (every
    action of s starts at ``q_init[s]``) or a full ``(n_states, n_actions)`` array.

    Q of a pair that was never tried keeps this value (a planner backs up only
    observed pairs), so ``q_init`` sets how optimistic the agent is about untried
    actions. Raises ValueError naming the bad value.
    """
    if isinstance(q_init, bool):
        raise ValueError(f"q_init must be a finite number or an array of them, got {q_init!r}")
    try:
        arr = np.asarray(q_init, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"q_init must be a finite number or an array of them, got {q_init!r}"
        ) from None
    if arr.ndim == 0:
        arr = np.full((n_states, n_actions), float(arr))
    elif arr.shape == (n_states,):
        arr = np.repeat(arr[:, None], n_actions, axis=1)
    elif arr.shape != (n_states, n_actions):
        raise ValueError(
            f"q_init must be a scalar or of shape ({n_states},) or ({n_states}, {n_actions}), "
            f"got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"q_init must be finite, got {q_init!r}")
    return np.ascontiguousarray(arr, dtype=np.float64).copy()
